"""Reading BVH files into a :class:`~mocapcompress.model.Clip` (or a sparse clip with its sidecar).

Conventions (see ``docs/formats/bvh.md``):

- ``Zrotation Yrotation Xrotation`` is the intrinsic order ``"ZYX"``:
  ``R = Rz(z) Ry(y) Rx(x)``, whatever order the joints use, per joint.
- A joint's local transform is ``T @ R``: position channels give the joint's
  local translation, replacing the OFFSET components they name; the order of
  position and rotation channels in the list does not matter.
- End sites become leaf joints with ``is_end=True`` named ``<parent>_end``
  (``<parent>_end2``... if that name is taken).
"""

from __future__ import annotations

import re
from collections import defaultdict
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from mocapcompress import rotations as rot
from mocapcompress.errors import FormatError
from mocapcompress.model import Clip, KeyframedClip, Skeleton

from . import _sidecar
from ._hierarchy import Hierarchy, Source, parse_hierarchy
from ._motion import parse_motion

__all__ = ["read_bvh", "sniff"]

_BOM = b"\xef\xbb\xbf"
_MOTION = re.compile(rb"(?<!\S)MOTION(?!\S)", re.IGNORECASE)
_TEXT_CONTROLS = set(b"\t\n\r\f\v")


def sniff(head: bytes) -> bool:
    """True when ``head`` starts with ``HIERARCHY`` (after a UTF-8 BOM and whitespace)."""
    h = head.lstrip()
    if h.startswith(_BOM):
        h = h[len(_BOM):].lstrip()
    return h[:9].upper() == b"HIERARCHY"


def _check_text(src: Source) -> None:
    head = src.data[:4096]
    for i, b in enumerate(head):
        if b < 32 and b not in _TEXT_CONTROLS or b == 127:
            raise src.error(f"binary data (byte 0x{b:02x}), not a BVH text file", i)


def read_bvh(path: Path, lenient: bool = False, keys: str = "", sparse: bool = True) -> Clip | KeyframedClip:
    """Read a BVH file.

    Parameters
    ----------
    path : Path
    lenient : bool
        Accept a ``Frames:`` count that disagrees with the data (a warning says so).
    keys : str
        Sidecar path; default ``NAME.keys.json`` beside the file, used when present.
    sparse : bool
        Use the sidecar (default). False reads the stored poses as a plain clip.

    Returns
    -------
    Clip, or KeyframedClip when a sidecar gives the key frames.
    """
    data = Path(path).read_bytes()
    # A BOM is blanked rather than cut so reported columns stay byte columns of the file.
    if data.startswith(_BOM):
        data = b"   " + data[3:]
    src = Source(str(path), data)
    _check_text(src)
    m = _MOTION.search(data)
    end = m.end() if m else len(data)
    h = parse_hierarchy(src, end)
    labels = [f"{h.names[j]} {c}" for j in range(len(h.names)) for c in h.channels[j]]
    motion = parse_motion(src, end, h.num_channels, labels, lenient=lenient)
    clip = _build_clip(h, motion.values, 1.0 / motion.frame_time, motion.frame_time_text)

    side = Path(keys) if keys else _sidecar.sidecar_path(path)
    if not sparse:
        return clip
    if not side.is_file():
        if keys:
            raise FormatError("sidecar not found (reader option keys=...)", side)
        return clip
    sc = _sidecar.load(side, clip.num_frames, motion.frame_time)
    meta = {**clip.metadata, "bvh:sidecar": str(side)}
    if sc.method is not None:
        meta["compress:method"] = sc.method
    if sc.stats is not None:
        meta["compress:stats"] = sc.stats
    if sc.params is not None:
        meta["compress:params"] = sc.params
    return KeyframedClip(
        skeleton=clip.skeleton,
        fps=sc.fps,
        num_frames=sc.num_frames,
        keys=sc.keys,
        rotations=clip.rotations,
        translations=clip.translations,
        interpolation=sc.interpolation,
        metadata=meta,
    )


def rotation_order(channels: tuple[str, ...]) -> str:
    """Intrinsic Euler order of a channel list (``"ZYX"``), '' when it has no rotation channels.

    Joints with one or two rotation channels get the missing axes appended (their
    angles are zero), so the order always names three distinct axes.
    """
    axes = "".join(c[0] for c in channels if c.endswith("rotation"))
    if not axes:
        return ""
    return axes + "".join(a for a in "XYZ" if a not in axes)


def euler_to_quat(angles: NDArray[np.float64], order: str) -> NDArray[np.float64]:
    """Quaternions ``(..., 4)`` from intrinsic Euler angles in degrees ``(..., 3)``.

    ``R = R_i(a) R_j(b) R_k(c)`` for ``order = ijk`` (three distinct axes): the
    same rotation as :func:`mocapcompress.rotations.from_euler` (scipy), written
    out as the product of the three axis quaternions, which is several times
    faster than scipy on long clips.
    """
    half = np.radians(angles) * 0.5
    s, c = np.sin(half), np.cos(half)
    sa, sb, sc = s[..., 0], s[..., 1], s[..., 2]
    ca, cb, cc = c[..., 0], c[..., 1], c[..., 2]
    i, j, k = ("XYZ".index(a) for a in order)
    eps = 1.0 if (j - i) % 3 == 1 else -1.0  # e_i x e_j = eps * e_k
    q = np.empty(angles.shape[:-1] + (4,))
    sa_cb, ca_sb = sa * cb, ca * sb
    ca_cb, sa_sb = ca * cb, sa * sb
    q[..., i] = cc * sa_cb + eps * sc * ca_sb
    q[..., j] = cc * ca_sb - eps * sc * sa_cb
    q[..., k] = sc * ca_cb + eps * cc * sa_sb
    q[..., 3] = cc * ca_cb - eps * sc * sa_sb
    return q


def _build_clip(h: Hierarchy, values: NDArray[np.float64], fps: float, frame_time: str) -> Clip:
    """Turn the parsed hierarchy and ``values (F, C)`` into local rotations and translations."""
    J = len(h.names)
    F = values.shape[0]
    offsets = h.offsets_array()
    skeleton = Skeleton(h.names, np.array(h.parents), offsets, is_end=np.array(h.is_end))
    rotations = np.empty((F, J, 4))
    rotations[:] = rot.IDENTITY
    translations = np.empty((F, J, 3))
    translations[:] = offsets
    orders = [rotation_order(ch) for ch in h.channels]
    # Joints sharing an order (and three rotation channels) go through scipy in one call.
    groups: dict[str, list[tuple[int, list[int]]]] = defaultdict(list)
    for j, channels in enumerate(h.channels):
        base = h.columns[j]
        rot_cols = [base + i for i, c in enumerate(channels) if c.endswith("rotation")]
        for i, c in enumerate(channels):
            if c.endswith("position"):
                translations[:, j, "XYZ".index(c[0])] = values[:, base + i]
        if len(rot_cols) == 3:
            groups[orders[j]].append((j, rot_cols))
        elif rot_cols:
            angles = np.zeros((F, 3))
            angles[:, : len(rot_cols)] = values[:, rot_cols]
            rotations[:, j] = euler_to_quat(angles, orders[j])
    for order, members in groups.items():
        joints = [j for j, _ in members]
        cols = np.array([c for _, c in members])  # (n, 3)
        rotations[:, joints] = euler_to_quat(values[:, cols], order)
    metadata = {
        "bvh:channels": tuple(h.channels),
        "bvh:orders": tuple(orders),
        "bvh:frame_time": frame_time,
    }
    return Clip(skeleton, fps, rotations, translations, metadata=metadata)
