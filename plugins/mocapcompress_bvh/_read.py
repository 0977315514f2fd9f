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

import hashlib
import re
from collections import defaultdict
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from mocapcompress import rotations as rot
from mocapcompress.atomic import timeline_too_large
from mocapcompress.errors import FormatError
from mocapcompress.model import Clip, KeyframedClip, Skeleton

from . import _sidecar
from ._hierarchy import Hierarchy, Source, parse_hierarchy
from ._motion import parse_motion

__all__ = ["read_bvh", "sniff"]

_BOM = b"\xef\xbb\xbf"
# MOTION opens a line (a joint may be called "Motion"); the loose form is the fallback.
_MOTION_LINE = re.compile(rb"^[ \t]*MOTION(?!\S)", re.MULTILINE)
_MOTION = re.compile(rb"(?<!\S)MOTION(?!\S)", re.IGNORECASE)
# Control bytes never found in text (tab, LF, VT, FF and CR are fine).
_BINARY = re.compile(rb"[\x00-\x08\x0e-\x1f\x7f]")


def sniff(head: bytes) -> bool:
    """True when ``head`` starts with ``HIERARCHY`` (after a UTF-8 BOM and whitespace)."""
    h = head.lstrip()
    if h.startswith(_BOM):
        h = h[len(_BOM):].lstrip()
    return h[:9].upper() == b"HIERARCHY"


def motion_offset(data: bytes) -> int:
    """Byte offset just past the MOTION keyword (the end of the data when there is none)."""
    m = _MOTION_LINE.search(data) or _MOTION.search(data)
    return m.end() if m else len(data)


def _check_text(src: Source) -> None:
    m = _BINARY.search(src.data, 0, 4096)
    if m is not None:
        raise src.error(f"binary data (byte 0x{m.group()[0]:02x}), not a BVH text file", m.start())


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
    digest = hashlib.sha256(data).hexdigest()  # a sidecar names the BVH it was written with
    # A BOM is blanked rather than cut so reported columns stay byte columns of the file.
    if data.startswith(_BOM):
        data = b"   " + data[3:]
    src = Source(str(path), data)
    _check_text(src)
    end = motion_offset(data)
    h = parse_hierarchy(src, end)
    labels = [f"{h.names[j]} {c}" for j in range(len(h.names)) for c in h.channels[j]]
    motion = parse_motion(src, end, h.num_channels, labels, lenient=lenient)
    too_large = timeline_too_large(motion.values.shape[0], len(h.names))
    if too_large is not None:
        raise FormatError(too_large, path)
    clip = _build_clip(h, motion.values, 1.0 / motion.frame_time, motion.frame_time_text)

    side = Path(keys) if keys else _sidecar.sidecar_path(path)
    if not sparse:
        return clip
    try:
        present = side.is_file()
    except OSError:  # a name the file system cannot hold (a 250-byte BVH name + .keys.json) is no sidecar
        present = False
    if not present:
        if keys:
            raise FormatError("sidecar not found (reader option keys=...)", side)
        return clip
    sc = _sidecar.load(side, clip.num_frames, motion.frame_time, digest, clip.num_joints)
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


#: Frames per block in the Euler -> quaternion pass: temporaries stay in cache.
BLOCK = 512


def euler_to_quat(angles: NDArray[np.float64], order: str) -> NDArray[np.float64]:
    """Quaternions ``(..., 4)`` from intrinsic Euler angles in degrees ``(..., 3)``.

    ``R = R_i(a) R_j(b) R_k(c)`` for ``order = ijk`` (three distinct axes): the
    same rotation as :func:`mocapcompress.rotations.from_euler` (scipy), written
    out as the product of the three axis quaternions. The half-angle sines and
    cosines come from one ``tan`` of the quarter angle (``s = 2t / (1 + t^2)``,
    ``c = (1 - t^2) / (1 + t^2)``, exact to rounding for angles within +-360
    degrees, the range they are reduced to): numpy's float64 ``tan`` is vectorised, ``sin`` and ``cos`` are not,
    and this is the hot loop of reading a long file.
    """
    a = np.moveaxis(angles, -1, 0)
    if a.size and np.abs(a).max() > 360.0:
        # Two whole turns leave an axis quaternion unchanged (one turn would negate it), so
        # the result stays a continuous function of the angles: no sign flips to repair later.
        a = a - 720.0 * np.rint(a * (1.0 / 720.0))
    t = np.tan(a * (np.pi / 720.0))
    t2 = t * t
    inv = 1.0 / (1.0 + t2)
    s = 2.0 * t * inv
    c = (1.0 - t2) * inv
    sa, sb, sc = s
    ca, cb, cc = c
    i, j, k = ("XYZ".index(x) for x in order)
    # e_i x e_j = eps * e_k; eps = -1 for the "odd" orders flips the cross terms.
    esc, ecc = (sc, cc) if (j - i) % 3 == 1 else (-sc, -cc)
    sa_cb, ca_sb, ca_cb, sa_sb = sa * cb, ca * sb, ca * cb, sa * sb
    q = np.empty((4,) + a.shape[1:])
    np.multiply(cc, sa_cb, out=q[i])
    q[i] += esc * ca_sb
    np.multiply(cc, ca_sb, out=q[j])
    q[j] -= esc * sa_cb
    np.multiply(sc, ca_cb, out=q[k])
    q[k] += ecc * sa_sb
    np.multiply(cc, ca_cb, out=q[3])
    q[3] -= esc * sa_sb
    return np.moveaxis(q, 0, -1)


def _as_slice(index: list[int]) -> slice | list[int]:
    """A slice when ``index`` is a run of consecutive integers (a view, not a gather), else the list."""
    if index and index == list(range(index[0], index[0] + len(index))):
        return slice(index[0], index[0] + len(index))
    return index


def _build_clip(h: Hierarchy, values: NDArray[np.float64], fps: float, frame_time: str) -> Clip:
    """Turn the parsed hierarchy and ``values (F, C)`` into local rotations and translations."""
    J = len(h.names)
    F = values.shape[0]
    offsets = h.offsets_array()
    skeleton = Skeleton(tuple(h.names), np.array(h.parents), offsets, is_end=np.array(h.is_end))
    rotations = np.empty((F, J, 4))
    translations = np.empty((F, J, 3))
    translations[:] = offsets
    orders = [rotation_order(ch) for ch in h.channels]
    # Only joints without rotation channels need the identity: the others are all written below.
    still = [j for j, o in enumerate(orders) if not o]
    rotations[:, still] = rot.IDENTITY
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
        joints = _as_slice([j for j, _ in members])
        cols = _as_slice([c for _, cs in members for c in cs])  # 3 n columns, joint-major
        n = len(members)
        for b in range(0, F, BLOCK):  # blocks of frames, each vectorised over frames and joints
            block = values[b : b + BLOCK, cols].reshape(-1, n, 3)
            rotations[b : b + BLOCK, joints] = euler_to_quat(block, order)
    metadata = {
        "bvh:channels": tuple(h.channels),
        "bvh:orders": tuple(orders),
        "bvh:frame_time": frame_time,
    }
    return Clip(skeleton, fps, rotations, translations, metadata=metadata)
