"""Writing a :class:`~mocapcompress.model.KeyframedClip` as BVH: sparse with a sidecar, or dense.

- Every frame a key: a plain BVH, no sidecar (the lossless BVH -> BVH case).
- Otherwise, by default: the K key poses (``Frames: K``, the source Frame Time)
  plus ``NAME.keys.json`` (see :mod:`._sidecar`).
- ``dense=True``: every source frame, reconstructed by ``kclip.sample()``.

Channel layout: ``metadata["bvh:channels"]`` when it fits the skeleton, else
6 channels (``Xposition Yposition Zposition Zrotation Yrotation Xrotation``) on
roots and on joints whose translation moves, 3 (``Zrotation Yrotation
Xrotation``) elsewhere. Channels are added where a given layout would lose
motion (a translation that moves on a joint without position channels).
"""

from __future__ import annotations

import os
from collections import defaultdict
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mocapcompress import rotations as rot
from mocapcompress.atomic import DigestWriter, OutputStage
from mocapcompress.errors import UnsupportedFeatureError
from mocapcompress.euler import continuous_euler
from mocapcompress.model import KeyframedClip, Skeleton

from . import _sidecar
from ._hierarchy import CHANNEL_NAMES, MAX_VALUE, NAME_STOPS
from ._read import rotation_order, snap_fps

__all__ = ["write_bvh", "channel_layout", "DEFAULT_ROOT", "DEFAULT_JOINT"]

DEFAULT_ROOT = ("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation")
DEFAULT_JOINT = ("Zrotation", "Yrotation", "Xrotation")
ANGLE_FORMAT = "%.6f"  # 5e-7 degrees: far below 1e-6 of body height over any chain
#: Scales within this of 1 (any axis, any key) are written as no scale: BVH has no scale channel, and
#: exporters leave float noise (a glTF skin's 1.00002). The one tolerance of the BVH writer; larger
#: scales are refused (docs/hardening.md).
SCALE_TOLERANCE = 1e-4


def _rest_scale(sk: Skeleton) -> float:
    """Extent of the rest pose (offsets composed without rotations), a length scale."""
    pos = np.zeros((sk.num_joints, 3))
    for j, p in enumerate(sk.parents):
        pos[j] = sk.offsets[j] + (pos[p] if p >= 0 else 0.0)
    extent = float(np.max(pos.max(axis=0) - pos.min(axis=0)))
    return extent if extent > 0 else 1.0


def _valid_layout(meta: Any, sk: Skeleton) -> bool:
    if not isinstance(meta, (tuple, list)) or len(meta) != sk.num_joints:
        return False
    for entry in meta:
        if not isinstance(entry, (tuple, list)) or len(set(entry)) != len(entry):
            return False
        if any(c not in CHANNEL_NAMES for c in entry):
            return False
    return True


def channel_layout(
    sk: Skeleton,
    rotations: NDArray[np.float64],
    translations: NDArray[np.float64],
    meta: Any,
) -> tuple[list[tuple[str, ...]], list[bool]]:
    """Channels per joint and which joints are written as ``End Site``.

    Parameters
    ----------
    sk : Skeleton
    rotations : ndarray, shape (F, J, 4)
    translations : ndarray, shape (F, J, 3)
    meta : Any
        ``metadata["bvh:channels"]``, used when it fits the skeleton.
    """
    tol = 1e-9 * _rest_scale(sk)
    moves = np.abs(translations - sk.offsets).max(axis=0) > tol  # (J, 3)
    turns = np.abs(rot.angle_between(rotations, rot.IDENTITY)).max(axis=0) > 1e-9  # (J,)
    has_children = np.zeros(sk.num_joints, bool)
    has_children[sk.parents[sk.parents >= 0]] = True
    given = _valid_layout(meta, sk)
    layout: list[tuple[str, ...]] = []
    end_site: list[bool] = []
    for j in range(sk.num_joints):
        if given:
            ch = tuple(meta[j])
        elif sk.is_end[j] and not has_children[j] and sk.parents[j] >= 0:
            ch = ()
        else:
            ch = DEFAULT_ROOT if sk.parents[j] < 0 or moves[j].any() else DEFAULT_JOINT
        pos = [c for c in ch if c.endswith("position")]
        if any(moves[j, a] and f"{'XYZ'[a]}position" not in pos for a in range(3)):
            ch = DEFAULT_ROOT[:3] + tuple(c for c in ch if c.endswith("rotation"))
        if not any(c.endswith("rotation") for c in ch) and turns[j] and not (sk.is_end[j] and not has_children[j]):
            ch = ch + DEFAULT_JOINT
        ch = _complete_rotation(ch, rotations[:, j])
        layout.append(ch)
        # A root is never an End Site: BVH has End Site blocks only inside a joint.
        end_site.append(bool(sk.is_end[j] and not has_children[j] and not ch and sk.parents[j] >= 0))
    return layout, end_site


def _complete_rotation(ch: tuple[str, ...], q: NDArray[np.float64]) -> tuple[str, ...]:
    """``ch`` with the missing rotation axes added when its 1 or 2 axes cannot hold ``q (F, 4)``.

    A source joint with ``CHANNELS 2 Zrotation Xrotation`` stays that way while
    the rotations written keep the third angle zero (a BVH -> BVH round trip);
    after interpolation or fitted key values they generally do not, and
    dropping the third angle would silently change the pose.
    """
    n = sum(c.endswith("rotation") for c in ch)
    if n == 0 or n == 3:
        return ch
    order = rotation_order(ch)
    missing = continuous_euler(q[:, None], order)[:, 0, n:]  # degrees, (F, 3 - n)
    if np.abs(missing).max() <= 1e-6:
        return ch
    return ch + tuple(f"{a}rotation" for a in order[n:])


def _number(x: float) -> str:
    return np.format_float_positional(float(x), trim="-")


def _check_names(path: Path, sk: Skeleton, end_site: Sequence[bool]) -> None:
    for j, name in enumerate(sk.names):
        if end_site[j]:
            continue
        if not name.strip() or "  " in name or name != name.strip() or any(c in name for c in "{}\t\r\n"):
            raise UnsupportedFeatureError(
                f"joint name {name!r} cannot be written to BVH (braces, tabs, line breaks or runs of spaces)", path
            )
        first = name.split(" ", 1)[0].encode("utf-8", "replace")
        if first in NAME_STOPS and first != b"MOTION":
            raise UnsupportedFeatureError(
                f"joint name {name!r} starts with the BVH keyword {first.decode()!r}: no BVH reader could tell it "
                f"from the keyword; rename the joint", path
            )


def _hierarchy(sk: Skeleton, layout: Sequence[tuple[str, ...]], end_site: Sequence[bool]) -> tuple[str, list[int]]:
    """HIERARCHY text and the joints in the order their channels appear in a motion line."""
    children: dict[int, list[int]] = defaultdict(list)
    for j, p in enumerate(sk.parents):
        children[int(p)].append(j)
    lines = ["HIERARCHY"]
    order: list[int] = []
    # Depth-first with an explicit stack (a closing brace is an entry too): no recursion limit on depth.
    stack: list[tuple[int, int, bool]] = [(root, 0, False) for root in reversed(children[-1])]
    while stack:
        j, depth, closing = stack.pop()
        ind = "\t" * depth
        if closing:
            lines.append(f"{ind}}}")
            continue
        offset = " ".join(_number(v) for v in sk.offsets[j])
        if end_site[j]:
            lines.extend([f"{ind}End Site", f"{ind}{{", f"{ind}\tOFFSET {offset}", f"{ind}}}"])
            continue
        lines.extend([f"{ind}{'ROOT' if sk.parents[j] < 0 else 'JOINT'} {sk.names[j]}", f"{ind}{{",
                      f"{ind}\tOFFSET {offset}", f"{ind}\tCHANNELS {len(layout[j])} {' '.join(layout[j])}".rstrip()])
        order.append(j)
        stack.append((j, depth, True))
        stack.extend((c, depth + 1, False) for c in reversed(children[j]))
    return "\n".join(lines) + "\n", order


def _motion_values(
    rotations: NDArray[np.float64],
    translations: NDArray[np.float64],
    layout: Sequence[tuple[str, ...]],
    order: Sequence[int],
) -> tuple[NDArray[np.float64], list[bool]]:
    """The motion block ``(F, C)`` and, per column, whether it is a position."""
    F = rotations.shape[0]
    by_order: dict[str, list[int]] = defaultdict(list)
    for j in order:
        o = rotation_order(layout[j])
        if o:
            by_order[o].append(j)
    angles: dict[int, NDArray[np.float64]] = {}
    for o, joints in by_order.items():
        e = continuous_euler(rotations[:, joints], o)  # (F, n, 3), one scipy call per order
        for i, j in enumerate(joints):
            angles[j] = e[:, i]
    columns: list[NDArray[np.float64]] = []
    is_pos: list[bool] = []
    for j in order:
        o = rotation_order(layout[j])
        for c in layout[j]:
            axis = c[0]
            if c.endswith("position"):
                columns.append(translations[:, j, "XYZ".index(axis)])
                is_pos.append(True)
            else:
                columns.append(angles[j][:, o.index(axis)])
                is_pos.append(False)
    values = np.stack(columns, axis=1) if columns else np.zeros((F, 0))
    return values, is_pos


def _check_range(path: Path, sk: Skeleton, values: NDArray[np.float64], is_pos: Sequence[bool],
                 layout: Sequence[tuple[str, ...]], order: Sequence[int]) -> None:
    """Refuse, before writing, what the BVH reader would refuse: a number beyond +-MAX_VALUE or non-finite."""
    bad = ~(np.abs(sk.offsets) <= MAX_VALUE)
    if bad.any():
        j, a = (int(v) for v in np.argwhere(bad)[0])
        raise UnsupportedFeatureError(
            f"joint {sk.names[j]!r} has offset {sk.offsets[j, a]:g}; the BVH reader refuses numbers beyond "
            f"+-{MAX_VALUE:g}", path)
    bad = ~(np.abs(values) <= MAX_VALUE)
    if bad.any():
        f, c = (int(v) for v in np.argwhere(bad)[0])
        labels = [(j, ch) for j in order for ch in layout[j]]
        j, ch = labels[c]
        raise UnsupportedFeatureError(
            f"joint {sk.names[j]!r} {ch} is {values[f, c]:g} at frame {f}; the BVH reader refuses numbers beyond "
            f"+-{MAX_VALUE:g}", path)


def _frame_time(kclip: KeyframedClip) -> str:
    """The source's Frame Time text when it reads back as ``fps`` (snapped), else the shortest exact decimal.

    ``0.008333`` stays ``0.008333`` for a 120 fps clip read from it, so the
    header keeps its bytes; the decimal of ``1/fps`` reads back as ``fps``.
    """
    text = kclip.metadata.get("bvh:frame_time")
    if isinstance(text, str):
        try:
            t = float(text)
            if t > 0 and abs(snap_fps(t) - kclip.fps) <= 1e-9 * kclip.fps:
                return text
        except (ValueError, ZeroDivisionError, OverflowError):
            pass
    return _number(1.0 / kclip.fps)


#: Frames formatted per block: one C-level format call each, and the text of one block in memory.
FORMAT_BLOCK = 4096


def bvh_chunks(kclip: KeyframedClip, rotations: NDArray[np.float64], translations: NDArray[np.float64],
               path: Path) -> Iterator[str]:
    """The BVH file for the poses ``rotations (F, J, 4)``, ``translations (F, J, 3)``, in pieces.

    The header first, then the motion block in blocks of :data:`FORMAT_BLOCK`
    frames, so a million-frame dense file never exists as one string.
    """
    sk = kclip.skeleton
    layout, end_site = channel_layout(sk, rotations, translations, kclip.metadata.get("bvh:channels"))
    _check_names(path, sk, end_site)
    header, order = _hierarchy(sk, layout, end_site)
    values, is_pos = _motion_values(rotations, translations, layout, order)
    _check_range(path, sk, values, is_pos, layout, order)
    # Enough decimals for positions that rounding stays below ~1e-9 of the body's size.
    decimals = int(np.clip(np.ceil(8.5 - np.log10(_rest_scale(sk))), 6, 12))
    row = " ".join(f"%.{decimals}f" if p else ANGLE_FORMAT for p in is_pos) + "\n"
    F = values.shape[0]
    yield header + f"MOTION\nFrames: {F}\nFrame Time: {_frame_time(kclip)}\n"
    for b in range(0, F, FORMAT_BLOCK):  # blocks of frames, not frames
        part = values[b : b + FORMAT_BLOCK]
        yield (row * part.shape[0]) % tuple(part.ravel()) if values.size else "\n" * part.shape[0]


def _exists(path: Path) -> bool:
    """``path.exists()``, False for a name the file system cannot hold (a 250-byte BVH's sidecar)."""
    try:
        return path.exists()
    except OSError:
        return False


def write_bvh(path: str | os.PathLike[str], kclip: KeyframedClip, *, stage: OutputStage,
              dense: bool = False) -> None:
    """Write ``kclip`` to ``path`` (and its sidecar when sparse) through ``stage``."""
    path = Path(path)
    if kclip.scales is not None:
        dev = np.abs(kclip.scales - 1.0)
        if not dev.max() <= SCALE_TOLERANCE:
            k, j = np.unravel_index(int(np.argmax(dev.max(axis=-1))), dev.shape[:2])
            raise UnsupportedFeatureError(
                f"BVH has no scale channels: joint {kclip.skeleton.names[j]!r} has scale "
                f"({', '.join(f'{v:g}' for v in kclip.scales[k, j])}) at key frame {kclip.keys[k]}", path)
    cubic = kclip.interpolation == "cubic"
    every = kclip.num_keys == kclip.num_frames and not cubic
    # BVH and its sidecar hold poses only: cubic keys are written densified (every frame from sample()).
    sparse = not every and not dense and not cubic
    if every or sparse:
        rotations, translations = kclip.rotations, kclip.translations
    else:
        clip = kclip.sample()
        rotations, translations = clip.rotations, clip.translations
    with open(stage(path), "w", encoding="utf-8", newline="\n") as fh:
        out = DigestWriter(fh)
        out.writelines(bvh_chunks(kclip, rotations, translations, path))
    side = _sidecar.sidecar_path(path)
    if sparse:
        stats = kclip.metadata.get("compress:stats")
        method = kclip.metadata.get("compress:method") or (stats or {}).get("method")
        params = kclip.metadata.get("compress:params")
        stage(side).write_text(_sidecar.dumps(
            bvh_name=path.name, keys=kclip.keys, num_frames=kclip.num_frames, fps=kclip.fps,
            frame_time=_frame_time(kclip), interpolation=kclip.interpolation,
            method=method if isinstance(method, str) else None,
            stats=stats if isinstance(stats, dict) else None,
            params=params if isinstance(params, dict) else None,
            bvh_sha256=out.hexdigest,
            scene=_sidecar.scene_of(kclip.metadata),
        ), encoding="utf-8", newline="\n")
    elif _exists(side):
        stage.remove(side)  # a sidecar from an earlier sparse write would misread this dense file
