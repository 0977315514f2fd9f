"""Reading BVH files into a :class:`~mocapcompress.model.Clip` (or a sparse clip with its sidecar).

Conventions (see ``docs/formats/bvh.md``):

- ``Zrotation Yrotation Xrotation`` is the intrinsic order ``"ZYX"``:
  ``R = Rz(z) Ry(y) Rx(x)``, whatever order the joints use, per joint.
- A joint's local transform is ``T @ R``: position channels give the joint's
  local translation, replacing the OFFSET components they name; the order of
  position and rotation channels in the list does not matter.
- End sites become leaf joints with ``is_end=True`` named ``<parent>_end``
  (``<parent>_end2``... if that name is taken).
- A Frame Time within 1e-4 (relative) of ``1/n`` for a whole ``n`` or an NTSC
  rate (``24000/1001``...) is that rate exactly (:func:`snap_fps`).
- BVH stores no unit and no up axis: ``unit=`` and ``up=`` declare them;
  otherwise the up axis is guessed from the rest pose (the unit is guessed by
  the host, :func:`mocapcompress.units.settle_unit`), or restored from a sidecar.
"""

from __future__ import annotations

import hashlib
import mmap
import os
import re
import threading
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from mocapcompress import rotations as rot
from mocapcompress.atomic import timeline_too_large
from mocapcompress.errors import FormatError
from mocapcompress.model import Clip, KeyframedClip, Skeleton
from mocapcompress.scratch import Scratch
from mocapcompress.units import declared_scene, with_scene

from ._hierarchy import Hierarchy, Source, parse_hierarchy
from ._motion import parse_motion
from ._sniff import BOM as _BOM
from ._sniff import sidecar_path, sniff

__all__ = ["read_bvh", "sniff", "snap_fps", "spare_cpu", "SNAP_TOLERANCE", "NTSC_RATES"]


def spare_cpu() -> bool:
    """Whether a second CPU is free for the read's ``tan`` thread.

    At least two CPUs to run on, and a 1-minute load average (this process counts) leaving one of
    them idle, as ``make -l`` judges. On a busy machine the thread waits for a CPU at every hand-over
    of the GIL: measured, a 10,000-frame read took 255 ms with it and 193 ms without at a load of 3
    on 2 CPUs, so the read stays serial there.
    """
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):
        load = 0.0
    return cpus >= 2 and load < cpus - 0.5

# MOTION opens a line (a joint may be called "Motion"); the loose form is the fallback.
_MOTION_LINE = re.compile(rb"^[ \t]*MOTION(?!\S)", re.MULTILINE)
_MOTION = re.compile(rb"(?<!\S)MOTION(?!\S)", re.IGNORECASE)
# Control bytes never found in text (tab, LF, VT, FF and CR are fine).
_BINARY = re.compile(rb"[\x00-\x08\x0e-\x1f\x7f]")


#: A Frame Time ``t`` is taken as the rate ``r`` when ``|t r - 1| <= SNAP_TOLERANCE``.
SNAP_TOLERANCE = 1e-4
#: The non-integer rates a Frame Time snaps to (NTSC video: 23.976, 29.97, 47.952, 59.94, 119.88 fps).
NTSC_RATES = tuple(n * 1000 / 1001 for n in (24, 30, 48, 60, 120))


def snap_fps(frame_time: float) -> float:
    """The frame rate of a Frame Time: the nearest whole or NTSC rate within :data:`SNAP_TOLERANCE`, else ``1/t``.

    Exporters print the Frame Time to 6 or 7 digits (``0.0333333``,
    ``0.008333``), so ``1/t`` is 30.00003 or 120.0048 fps: a clock that drifts
    against the capture's real rate. ``0.008333 * 120 = 0.99996`` is within
    1e-4, so it is 120 fps; ``0.0417083750417`` is 24000/1001.
    """
    raw = 1.0 / frame_time
    candidates = [float(round(raw))] if raw >= 0.5 else []
    best = min([*candidates, *NTSC_RATES], key=lambda r: abs(frame_time * r - 1.0))
    return best if abs(frame_time * best - 1.0) <= SNAP_TOLERANCE else raw


def motion_offset(data: bytes) -> int:
    """Byte offset just past the MOTION keyword (the end of the data when there is none)."""
    m = _MOTION_LINE.search(data) or _MOTION.search(data)
    return m.end() if m else len(data)


def _check_text(src: Source) -> None:
    m = _BINARY.search(src.data, 0, 4096)
    if m is not None:
        raise src.error(f"binary data (byte 0x{m.group()[0]:02x}), not a BVH text file", m.start())


#: Files at least this large are mapped (:func:`_file_data`) rather than read into a ``bytes``.
MAP_BYTES = 32 << 20


def _file_data(path: Path) -> bytes | mmap.mmap:
    """The file's bytes: a read-only map of it from :data:`MAP_BYTES` on, else read.

    A map hands the parse the page cache's own pages; reading copies them into as many fresh pages,
    faulted in at ~2.5 ms a MiB on this VM: ~0.15-0.45 s of a 200,000-frame (189 MiB) read. The cost
    of a map is that a file truncated by another process while it is parsed ends the process
    (SIGBUS) instead of failing the read; files that cannot be mapped (pipes, some file systems)
    are read.
    """
    with open(path, "rb") as fh:
        if os.fstat(fh.fileno()).st_size >= MAP_BYTES:
            try:
                return mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
            except (OSError, ValueError):  # not mappable: read it as before
                pass
        return fh.read()


def _release(data: bytes | mmap.mmap) -> None:
    """Unmap ``data`` now if it is a map (it may still be viewed if the parse failed: then it goes
    with its last reference)."""
    if isinstance(data, mmap.mmap):
        try:
            data.close()
        except BufferError:
            pass


class _MappedSource(Source):
    """A :class:`Source` over a mapped file (``mmap`` has no ``count``; messages copy the text before
    the offset)."""

    def where(self, offset: int) -> tuple[int, int]:
        return Source(self.path, self.data[:offset]).where(offset)


def read_bvh(path: Path, lenient: bool = False, keys: str = "", sparse: bool = True, unit: str = "",
             up: str = "") -> Clip | KeyframedClip:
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
    unit : str
        ``cm``, ``mm``, ``m``, ``inch`` or metres per unit: declares the unit
        (``metadata["unit:source"] = "user"``). Default: the sidecar's, else guessed by the host.
    up : str
        ``Y`` or ``Z``: declares the up axis. Default: the sidecar's, else guessed from the rest pose.

    Returns
    -------
    Clip, or KeyframedClip when a sidecar gives the key frames.
    """
    declared = declared_scene(unit, up, "reader 'bvh'")  # a bad option fails before the file is read
    data = _file_data(Path(path))
    try:
        side = Path(keys) if keys else sidecar_path(path)
        present = False
        if sparse:
            try:
                present = side.is_file()
            except OSError:  # a name the file system cannot hold (a 250-byte BVH name + .keys.json) is no sidecar
                present = False
        # A sidecar names the BVH it was written with; without one the hash is not needed (0.2 s at 200k frames).
        digest = hashlib.sha256(data).hexdigest() if present else ""
        # A BOM is blanked rather than cut so reported columns stay byte columns of the file.
        text = b"   " + data[3:] if data[:3] == _BOM else data
        src = Source(str(path), text) if isinstance(text, bytes) else _MappedSource(str(path), text)  # type: ignore[arg-type]
        _check_text(src)
        end = motion_offset(text)  # type: ignore[arg-type]
        h = parse_hierarchy(src, end)
        labels = [f"{h.names[j]} {c}" for j in range(len(h.names)) for c in h.channels[j]]
        frames = _Frames(h)  # the clip's arrays, filled chunk by chunk as the motion block is parsed
        motion = parse_motion(src, end, h.num_channels, labels, lenient=lenient, sink=frames)
        del src, text
    finally:
        _release(data)
    del data  # the text is done with: the Clip's checks below run without it in memory
    too_large = timeline_too_large(motion.num_frames, len(h.names))
    if too_large is not None:
        raise FormatError(too_large, path)
    clip = _build_clip(h, motion.values, snap_fps(motion.frame_time), motion.frame_time_text,
                       frames if motion.values is None else None)

    if not present and keys and sparse:
        raise FormatError("sidecar not found (reader option keys=...)", side)
    if not present:
        return with_scene(clip, declared)
    from . import _sidecar  # only with a sidecar: its JSON checks are no part of a plain read

    sc = _sidecar.load(side, clip.num_frames, motion.frame_time, digest, clip.num_joints, bvh_fps=clip.fps)
    meta = {**with_scene(clip, sc.scene, declared).metadata, "bvh:sidecar": str(side)}
    if sc.method is not None:
        meta["compress:method"] = sc.method
    if sc.stats is not None:
        meta["compress:stats"] = sc.stats
    if sc.params is not None:
        meta["compress:params"] = sc.params
    return KeyframedClip(
        skeleton=clip.skeleton,
        fps=clip.fps,  # the Frame Time's rate, snapped: a sidecar of an older version may hold 1 / t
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


#: Frames per block in the Euler -> quaternion pass: temporaries stay in cache, and the angle
#: reduction (:func:`_tan_arguments`) is decided per block.
BLOCK = 512
#: Fewest tangents of one chunk worth a thread for their ``np.tan``; fewer are computed in line.
#: None: those that take :data:`OVERLAP_SECONDS` at this machine's ``tan`` speed (:func:`tan_seconds`).
OVERLAP_VALUES: int | None = None
#: The ``tan`` time of one chunk worth a thread: starting and joining one cost ~0.15 ms here on an
#: idle machine, ~1 ms on a busy one (it waits for a CPU). NumPy's SIMD ``tan`` (AVX-512: ~1 ns a
#: value) makes a 1 MiB chunk's ~0.1 ms, so it stays in line; a scalar one (~20-30 ns) gives 2-3 ms.
OVERLAP_SECONDS = 1e-3


def tan_seconds() -> float:
    """Seconds per float64 ``np.tan`` of a quarter angle on this machine, measured once per process
    (best of 3 over 4,096 values: 5 us with SIMD, ~0.1 ms without)."""
    global _TAN_SECONDS
    if _TAN_SECONDS is None:
        t = np.linspace(-np.pi / 4, np.pi / 4, 4096)
        best = float("inf")
        for _ in range(3):
            start = time.perf_counter()
            np.tan(t, out=t)
            best = min(best, time.perf_counter() - start)
        _TAN_SECONDS = best / t.size
    return _TAN_SECONDS


_TAN_SECONDS: float | None = None


def overlap_values() -> int:
    """:data:`OVERLAP_VALUES`, or the tangents whose ``tan`` takes :data:`OVERLAP_SECONDS` here."""
    if OVERLAP_VALUES is not None:
        return OVERLAP_VALUES
    return max(1, int(OVERLAP_SECONDS / max(tan_seconds(), 1e-12)))


def euler_to_quat(angles: NDArray[np.float64], order: str) -> NDArray[np.float64]:
    """Quaternions ``(..., 4)`` from intrinsic Euler angles in degrees ``(..., 3)``.

    ``R = R_i(a) R_j(b) R_k(c)`` for ``order = ijk`` (three distinct axes): the
    same rotation as :func:`mocapcompress.rotations.from_euler` (scipy), written
    out as the product of the three axis quaternions. The half-angle sines and
    cosines come from one ``tan`` of the quarter angle (``s = 2t / (1 + t^2)``,
    ``c = (1 - t^2) / (1 + t^2)``, exact to rounding for angles within +-360
    degrees, the range they are reduced to): numpy's float64 ``tan`` is vectorised, ``sin`` and ``cos`` are not,
    and this is the hot loop of reading a long file.

    The three steps are :func:`_tan_arguments` (the angle reduction, decided over all of
    ``angles``), ``np.tan`` and :func:`_from_half_tangents`; :class:`_Frames` runs the ``tan`` of a
    long file on the second core while the next chunk is parsed.
    """
    t = _tan_arguments(np.moveaxis(angles, -1, 0))
    np.tan(t, out=t)
    return np.moveaxis(_from_half_tangents(t, order), 0, -1)


def _tan_arguments(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """The quarter angles in radians, ``(3, ...)`` (a new array), of angles ``a (3, ...)`` in degrees."""
    if a.size and (a.max() > 360.0 or a.min() < -360.0):  # |a| > 360 somewhere, without an abs temporary
        # Two whole turns leave an axis quaternion unchanged (one turn would negate it), so
        # the result stays a continuous function of the angles: no sign flips to repair later.
        a = a - 720.0 * np.rint(a * (1.0 / 720.0))
    return a * (np.pi / 720.0)


def _from_half_tangents(t: NDArray[np.float64], order: str, out: NDArray[np.float64] | None = None,
                        scratch: Scratch | None = None) -> NDArray[np.float64]:
    """Quaternions ``(4, ...)`` (component first) from ``t = tan(angle / 4)``, ``(3, ...)``, of ``order``.

    ``out`` ``(4, ...)`` receives them when given; ``scratch`` holds the temporaries across calls.
    Every step is the same element-wise operation, on the same operands, with or without them.
    """
    w = Scratch() if scratch is None else scratch
    shape, row = t.shape, t.shape[1:]
    t2 = np.multiply(t, t, out=w.get("t2", shape))
    inv = np.add(1.0, t2, out=w.get("inv", shape))
    np.divide(1.0, inv, out=inv)  # 1 / (1 + t^2)
    s = np.multiply(2.0, t, out=w.get("s", shape))
    s *= inv  # (2 t) / (1 + t^2)
    c = np.subtract(1.0, t2, out=t2)
    c *= inv  # (1 - t^2) / (1 + t^2)
    sa, sb, sc = s
    ca, cb, cc = c
    i, j, k = ("XYZ".index(x) for x in order)
    # e_i x e_j = eps * e_k; eps = -1 for the "odd" orders flips the cross terms.
    if (j - i) % 3 == 1:
        esc, ecc = sc, cc
    else:
        esc, ecc = np.negative(sc, out=w.get("esc", row)), np.negative(cc, out=w.get("ecc", row))
    sa_cb = np.multiply(sa, cb, out=w.get("sa_cb", row))
    ca_sb = np.multiply(ca, sb, out=w.get("ca_sb", row))
    ca_cb = np.multiply(ca, cb, out=w.get("ca_cb", row))
    sa_sb = np.multiply(sa, sb, out=w.get("sa_sb", row))
    term = w.get("term", row)
    q = np.empty((4,) + row) if out is None else out
    np.multiply(cc, sa_cb, out=q[i])
    q[i] += np.multiply(esc, ca_sb, out=term)
    np.multiply(cc, ca_sb, out=q[j])
    q[j] -= np.multiply(esc, sa_cb, out=term)
    np.multiply(sc, ca_cb, out=q[k])
    q[k] += np.multiply(ecc, sa_sb, out=term)
    np.multiply(cc, ca_cb, out=q[3])
    q[3] -= np.multiply(esc, sa_sb, out=term)
    return q


def _as_slice(index: list[int]) -> slice | list[int]:
    """A slice when ``index`` is a run of consecutive integers (a view, not a gather), else the list."""
    if index and index == list(range(index[0], index[0] + len(index))):
        return slice(index[0], index[0] + len(index))
    return index


#: Stream the motion block (see :class:`_Frames`) when its ``(F, C)`` float64 values would take at
#: least this much. Streaming never builds that array (above glibc's largest mmap threshold, 32 MiB,
#: every such array is fresh pages, about 2.5 ms per MiB to fault in here), and it lets the ``tan`` of
#: one chunk run on the second core while the next chunk is parsed (:meth:`_Frames._rotate`), where
#: ``tan`` is slow enough for that to pay (:func:`overlap_values`; with a scalar ``tan`` the main
#: thread spent ~20 ms less at 10,000 frames of 96 channels). Below this a block is a few hundred
#: frames and either path takes about a millisecond.
STREAM_BYTES = 1 << 20


class _Frames:
    """The clip's rotations and translations, filled from the motion block's rows in order.

    Rows are converted in blocks of :data:`BLOCK` frames per group of joints
    sharing a rotation order, at the same block boundaries however the rows
    arrive (a remainder waits for the next rows): the angle reduction in
    :func:`euler_to_quat` is decided per block, and this keeps every bit of
    the result, signed zeros included, the same as converting the whole block
    at once. Also a :class:`~._motion.FrameSink`.
    """

    def __init__(self, h: Hierarchy) -> None:
        self.h = h
        self.orders = [rotation_order(ch) for ch in h.channels]
        self.positions: list[tuple[int, int, int]] = []  # (joint, axis, column)
        self.partial: list[tuple[int, list[int]]] = []  # joints with one or two rotation channels
        groups: dict[str, list[tuple[int, list[int]]]] = defaultdict(list)
        for j, channels in enumerate(h.channels):
            base = h.columns[j]
            rot_cols = [base + i for i, c in enumerate(channels) if c.endswith("rotation")]
            self.positions += [(j, "XYZ".index(c[0]), base + i) for i, c in enumerate(channels)
                               if c.endswith("position")]
            if len(rot_cols) == 3:
                groups[self.orders[j]].append((j, rot_cols))
            elif rot_cols:
                self.partial.append((j, rot_cols))
        # Joints sharing an order (and three rotation channels) are converted together.
        self.groups = [(order, _as_slice([j for j, _ in members]), _as_slice([c for _, cs in members for c in cs]),
                        len(members)) for order, members in groups.items()]
        self.rows = 0
        self.carry: NDArray[np.float64] | None = None
        self.streaming = False  # fed by the parse chunk by chunk (begin), not all rows at once
        self.overlap = 0  # tangents of a chunk worth a thread of their own (begin, when a CPU is spare); 0: never
        # Chunks whose tangents are being (or were) computed: (thread or None, tangents (3, W, n), first row).
        self.pending: list[tuple[threading.Thread | None, NDArray[np.float64], int]] = []
        self.scratch = Scratch()  # the quaternion step's temporaries, shared by its blocks
        self.buffers: list[NDArray[np.float64]] = []  # the pending chunks' tangents (_tangents)

    def begin(self, frames: int) -> bool:
        """Allocate for ``frames`` rows; False (nothing streamed) when the block is small (below
        :data:`STREAM_BYTES`), the timeline too large to hold, or a joint has one or two rotation
        channels (those are converted over all frames at once)."""
        if (frames * self.h.num_channels * 8 < STREAM_BYTES or self.partial
                or timeline_too_large(frames, len(self.h.names)) is not None):
            return False
        self.allocate(frames)
        self.streaming = True
        # A thread for the tan only where a CPU is free to run it and the tan is slow enough to pay for it.
        self.overlap = overlap_values() if spare_cpu() else 0
        return True

    def allocate(self, frames: int) -> None:
        J = len(self.h.names)
        self.rotations = np.empty((frames, J, 4))
        self.translations = np.empty((frames, J, 3))
        self.translations[:] = self.h.offsets_array()
        # Only joints without rotation channels need the identity: the others are all written.
        self.rotations[:, [j for j, o in enumerate(self.orders) if not o]] = rot.IDENTITY
        self.rows, self.carry = 0, None
        self.pending.clear()

    def feed(self, values: NDArray[np.float64]) -> None:
        """The next rows ``(n, C)``: positions at once, rotations in whole blocks (the rest waits)."""
        self._settle()  # the previous chunk's tangents were computed while this one was parsed
        r0, n = self.rows, len(values)
        for j, axis, col in self.positions:
            self.translations[r0 : r0 + n, j, axis] = values[:, col]
        for j, cols in self.partial:  # only fed all frames at once (begin declines streaming)
            angles = np.zeros((n, 3))
            angles[:, : len(cols)] = values[:, cols]
            self.rotations[r0 : r0 + n, j] = euler_to_quat(angles, self.orders[j])
        self.rows += n
        if self.carry is not None:  # complete the waiting block with the first rows (a small copy)
            need = BLOCK - len(self.carry)
            head = np.concatenate([self.carry, values[:need]])
            if len(head) < BLOCK:
                self.carry = head
                return
            self._rotate(head, r0 - len(self.carry))
            values, r0 = values[need:], r0 + need
        whole = len(values) // BLOCK * BLOCK  # r0 is on a block boundary: so is r0 + whole
        self._rotate(values[:whole], r0)
        self.carry = values[whole:].copy() if whole < len(values) else None

    def finish(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The filled ``rotations (F, J, 4)`` and ``translations (F, J, 3)``."""
        if self.carry is not None:
            self._rotate(self.carry, self.rows - len(self.carry))
            self.carry = None
        self._settle()
        return self.rotations, self.translations

    def _rotate(self, values: NDArray[np.float64], r0: int) -> None:
        """Rotations of rows ``r0 ...`` from ``values``, which start on a block boundary.

        The quarter-angle tangents of every group go into one array and one ``np.tan`` call, which
        releases the GIL: for a chunk whose ``tan`` is slow enough (:func:`overlap_values`) it runs
        on a thread of its own while the parse goes on with the next chunk (``loadtxt`` holds the
        GIL, so nothing else of the conversion could overlap it; Arrow releases it), and the
        quaternions are formed at the next call.
        """
        W = len(values)
        if W == 0 or not self.groups:
            return
        t = self._tangents(W)
        at = 0
        for _, _, cols, n in self.groups:
            a = np.moveaxis(values[:, cols].reshape(W, n, 3), -1, 0)  # (3, W, n)
            part = t[:, :, at : at + n]
            if a.max() > 360.0 or a.min() < -360.0:  # some block's angles need reducing: block by block
                for b in range(0, W, BLOCK):
                    part[:, b : b + BLOCK] = _tan_arguments(a[:, b : b + BLOCK])
            else:  # no block reduces: the arguments of every block at once, the same values
                np.multiply(a, np.pi / 720.0, out=part)
            at += n
        worker = None
        if self.streaming and self.overlap and t.size >= self.overlap:  # more chunks follow: their parse hides this
            worker = threading.Thread(target=np.tan, args=(t,), kwargs={"out": t}, daemon=True)
            worker.start()  # returns once the thread runs: it holds the GIL until np.tan lets it go
        else:
            np.tan(t, out=t)
        self.pending.append((worker, t, r0))

    def _tangents(self, W: int) -> NDArray[np.float64]:
        """A ``(3, W, n)`` array for the tangents of ``W`` rows of every group's ``n`` joints.

        Taken from a buffer per pending chunk (at most two: a completed carry and a chunk's whole
        blocks), kept from one chunk to the next: a fresh ~1 MB array per chunk would be fresh pages
        per chunk (see :mod:`mocapcompress.scratch`). A pending chunk's buffer is not handed out again
        before :meth:`_settle` has joined its thread and read it.
        """
        slot, size = len(self.pending), 3 * W * sum(n for *_, n in self.groups)
        while len(self.buffers) <= slot:
            self.buffers.append(np.empty(0))
        if self.buffers[slot].size < size:
            self.buffers[slot] = np.empty(size + size // 4)  # chunks differ by a few rows: some room
        return self.buffers[slot][:size].reshape(3, W, -1)

    def _settle(self) -> None:
        """Form the quaternions of every chunk whose tangents are under way or done."""
        for worker, t, r0 in self.pending:
            if worker is not None:
                worker.join()
            at = 0
            for order, joints, _, n in self.groups:
                for b in range(0, t.shape[1], BLOCK):  # blocks of frames: the temporaries stay in cache
                    part = t[:, b : b + BLOCK, at : at + n]
                    q = _from_half_tangents(part, order, self.scratch.get("q", (4,) + part.shape[1:]),
                                            self.scratch)
                    self.rotations[r0 + b : r0 + b + q.shape[1], joints] = np.moveaxis(q, 0, -1)
                at += n
        self.pending.clear()


def _build_clip(h: Hierarchy, values: NDArray[np.float64] | None, fps: float, frame_time: str,
                frames: _Frames | None = None) -> Clip:
    """Turn the parsed hierarchy and ``values (F, C)`` (or ``frames`` streamed by the parse) into a Clip."""
    if frames is None:
        if values is None:
            raise ValueError("_build_clip needs the values or the frames streamed from them")
        frames = _Frames(h)
        frames.allocate(values.shape[0])
        frames.feed(values)
    rotations, translations = frames.finish()
    skeleton = Skeleton(tuple(h.names), np.array(h.parents), h.offsets_array(), is_end=np.array(h.is_end))
    metadata = {
        "bvh:channels": tuple(h.channels),
        "bvh:orders": tuple(frames.orders),
        "bvh:frame_time": frame_time,
    }
    return Clip(skeleton, fps, rotations, translations, metadata=metadata)
