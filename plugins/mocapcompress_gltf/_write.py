"""glTF 2.0 writer: a skinned figure and one sparse animation of the key poses.

Layout of what is written (see ``docs/formats/gltf.md``):

- nodes ``0..J-1``: one per joint, named after it, in the skeleton's order;
  node TRS is the first key pose (so a constant channel is exactly the node's
  value), in metres; beside quantized channels its rotation is rounded to 6
  places. A skeleton with several roots gets one extra untransformed node
  holding them, as glTF skins need a common root.
- a node with the figure mesh and the skin, at the scene root, untransformed
  (glTF ignores a skinned mesh node's own transform).
- the skin: every joint, inverse bind matrices of the skeleton's rest pose
  (``offsets`` and ``rest_rotations``), which is also the pose the mesh is built in.
- one animation: a rotation channel for every joint whose rotation changes
  between keys, translation and scale channels where those change; LINEAR
  samplers with rotations as normalized shorts (``quantize``), each track
  keeping only the pose keys it needs (``channel_tolerance``, :func:`channel_keys`),
  tracks with equal key sets sharing a key-time accessor (``keys / fps``
  seconds, from 0); or CUBICSPLINE for a ``"cubic"`` clip (float, every pose
  key): per key in-tangent, value, out-tangent, tangents per second (glTF
  multiplies them by the key interval itself).
- one buffer view per kind of data; with ``meshopt`` each compressed with
  ``EXT_meshopt_compression`` (the fallback-less, required form).
"""

from __future__ import annotations

import base64
import functools
import hashlib
import importlib
import json
import os
import struct
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple
from urllib.parse import quote

import numpy as np
from numpy.typing import NDArray

from mocapcompress import kinematics
from mocapcompress import rotations as rot
from mocapcompress.atomic import timeline_too_large
from mocapcompress.errors import FormatError, MissingDependencyError, MocapError, OptionError, UnsupportedFeatureError
from mocapcompress.figure import BoneStyle, bone_figure, octahedron, skeleton_extent
from mocapcompress.jsonvalue import json_value
from mocapcompress.model import MEAN_ERROR_ESTIMATE, Clip, KeyframedClip

from . import _document
from ._container import BIN_DIGEST
from ._read import MAX_DENSE, MAX_FRAMES, _off_grid
from ._units import resolve_unit_scale

__all__ = ["write", "encode", "GENERATOR"]

GENERATOR = "mocapcompress gltf writer"
_FLOAT, _UBYTE, _SHORT, _USHORT, _UINT = 5126, 5121, 5122, 5123, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_MAX_SIZE_ITERATIONS = 4
_MESHOPT = "EXT_meshopt_compression"
_CHUNK_JSON, _CHUNK_BIN = 0x4E4F534A, 0x004E4942
#: Default ``channel_tolerance``: displacement a dropped per-channel key may cause, as a fraction of body height.
CHANNEL_TOLERANCE = 1e-3
#: Shortest lever arm a rotation error is charged for (fraction of body height): a joint with no descendant
#: (an end site) still keeps a sane orientation.
_MIN_REACH = 0.05
_MAX_ROUNDS = 256
#: JSON bytes of one more key-time accessor (with its min/max), against which dropped keys are weighed.
_TIME_ACCESSOR_JSON = 100
#: Values (left-out keys x tracks) :func:`set_fits` interpolates at once.
_SET_BLOCK = 1 << 16
#: Keys per window of time in :func:`set_fits`: a pair off in one window is not measured in the next.
_SET_WINDOW = 256


def _meshopt() -> Any:
    try:
        # no type information in the package: imported by name, used as Any
        meshopt: Any = importlib.import_module("meshopt")
    except ImportError:  # pragma: no cover - depends on the environment
        raise MissingDependencyError("meshopt", "gltf", "EXT_meshopt_compression") from None
    return meshopt


def _short(values: NDArray[np.float32]) -> list[float]:
    """float32 values as the shortest decimals that read back as the same float32 (smaller JSON)."""
    return [float(np.format_float_positional(v, unique=True, trim="-")) for v in values]


#: Buffer views, one per kind of data (fewer JSON objects than one per accessor): target, meshopt mode, filter.
_KINDS: dict[str, tuple[int | None, str, str]] = {
    "ibm": (None, "ATTRIBUTES", "NONE"),
    "vertex": (_ARRAY_BUFFER, "ATTRIBUTES", "NONE"),  # interleaved POSITION, JOINTS_0, WEIGHTS_0
    "indices": (_ELEMENT_ARRAY_BUFFER, "TRIANGLES", "NONE"),
    "time": (None, "ATTRIBUTES", "NONE"),
    # QUATERNION needs 8-byte rows: normalized shorts (float rotations get no filter)
    "rotation": (None, "ATTRIBUTES", "QUATERNION"),
    "translation": (None, "ATTRIBUTES", "NONE"),
    "scale": (None, "ATTRIBUTES", "NONE"),
    # rows the EXPONENTIAL filter encoded (:meth:`_Blob.exponential_filter`): meshopt, LINEAR, within a budget
    "translation_exp": (None, "ATTRIBUTES", "EXPONENTIAL"),
    "scale_exp": (None, "ATTRIBUTES", "EXPONENTIAL"),
}


class _Blob:
    """The binary buffer: one buffer view per data kind, each 4-byte aligned, accessors at offsets in it.

    With ``meshopt`` every view is stored compressed (``EXT_meshopt_compression``) in buffer 0 and
    points into a fallback buffer 1 without data, the extension's fallback-less required form.
    With ``dry`` only sizes are kept (the every-frame size estimate).
    """

    def __init__(self, gltf: _document.GLTF2, *, meshopt: bool = False, dry: bool = False) -> None:
        self.gltf = gltf
        self.lib = _document
        self.meshopt = meshopt
        self.dry = dry
        self.parts: dict[str, list[NDArray[Any]]] = {}
        self.lengths: dict[str, int] = {}
        self.strides: dict[str, int] = {}
        self.index: dict[str, int] = {}

    def add(self, kind: str, array: NDArray[Any] | tuple[int, int]) -> tuple[int, int]:
        """Append rows to ``kind``'s view: ``array`` (n, ...) or, dry, ``(rows, row_bytes)``; (view, byteOffset)."""
        if kind not in self.index:
            self.gltf.bufferViews.append(self.lib.BufferView(buffer=0))
            self.index[kind] = len(self.gltf.bufferViews) - 1
            self.parts[kind], self.lengths[kind] = [], 0
        if isinstance(array, tuple):
            rows, row = array
        else:
            array = np.ascontiguousarray(array).astype(array.dtype.newbyteorder("<"), copy=False)
            rows, row = len(array), array.nbytes // max(len(array), 1)
            if not self.dry:
                self.parts[kind].append(array)
        offset = self.lengths[kind]
        self.lengths[kind] += rows * row
        self.strides[kind] = row
        return self.index[kind], offset

    def accessor(self, kind: str, array: NDArray[Any] | tuple[int, int], ctype: int, count: int, type_: str,
                 **extra: Any) -> int:
        view, offset = self.add(kind, array)
        # None leaves a default out of the JSON (:func:`._document.drop_empty`): byteOffset 0, normalized false.
        extra.setdefault("normalized", None)
        self.gltf.accessors.append(
            self.lib.Accessor(bufferView=view, byteOffset=offset or None, componentType=ctype, count=count,
                              type=type_, **extra)
        )
        return len(self.gltf.accessors) - 1

    def finish(self) -> bytes:
        """Lay the views out in the buffer(s); the GLB/``.bin`` data, padded to 4 bytes (empty when dry).

        ``self.length`` is the buffer's byteLength (also when dry), ``self.fallback_length`` the
        fallback buffer's with meshopt.
        """
        data = bytearray()
        pos = fallback = 0
        mo = _meshopt() if self.meshopt else None
        for kind, v in self.index.items():
            view = self.gltf.bufferViews[v]
            target, mode, filt = _KINDS[kind]
            length, stride = self.lengths[kind], self.strides[kind]
            view.target = target
            if kind == "vertex":
                view.byteStride = stride
            raw = b"".join(a.tobytes() for a in self.parts[kind])
            if mo is None:
                pos += -pos % 4
                view.byteOffset, view.byteLength = pos or None, length
                pos += length
                if not self.dry:
                    data.extend(b"\0" * (pos - length - len(data)))
                    data.extend(raw)
                continue
            count = length // stride
            rows = np.frombuffer(raw, np.uint8).reshape(count, stride)
            if mode == "TRIANGLES":
                packed = mo.encode_gltf_buffer(rows.view(np.uint16 if stride == 2 else np.uint32).ravel(), mode)
            else:
                packed = mo.encode_gltf_buffer(rows, mode)
            if filt == "QUATERNION" and stride != 8:
                filt = "NONE"  # float rotations (quantize=false): the filter needs 8-byte rows
            data.extend(b"\0" * (-len(data) % 4))
            ext: dict[str, Any] = {"buffer": 0, "byteOffset": len(data), "byteLength": len(packed),
                                   "byteStride": stride, "count": count, "mode": mode}
            if filt != "NONE":
                ext["filter"] = filt
            if not ext["byteOffset"]:
                del ext["byteOffset"]
            data.extend(packed)
            fallback += -fallback % 4
            view.buffer, view.byteOffset, view.byteLength = 1, fallback or None, length
            view.extensions = {_MESHOPT: ext}
            fallback += length
        if mo is not None:
            pos = len(data)
        pos += -pos % 4
        data.extend(b"\0" * (-len(data) % 4))
        self.length, self.fallback_length = pos, fallback
        return bytes(data)

    @staticmethod
    def quaternion_filter(values: NDArray[np.float64], bits: int = 16) -> NDArray[np.int16]:
        """Unit quaternions ``(..., 4)`` as the meshopt QUATERNION filter stores them with ``bits``
        bits a component (:func:`meshopt_rotation_bits`), shape (n, 4).

        The rows are the filter's encoding (decoders turn them into normalized shorts), which the
        attribute codec then compresses.
        """
        rows = _meshopt().encode_filter_quat(np.asarray(values, np.float32).reshape(-1, 4), 8, bits)
        return np.ascontiguousarray(rows).view(np.int16).reshape(-1, 4)

    @staticmethod
    def exponential_filter(values: NDArray[np.float32], bits: int) -> NDArray[np.uint32]:
        """One track's vectors as the meshopt EXPONENTIAL filter stores them: a ``bits``-bit mantissa
        each, one exponent per component for the whole track (the filter's SharedComponent mode: on
        05_06's root, 287 bytes at 12 bits against 301 with one exponent per vector). Each word carries
        its exponent, so tracks of one buffer view may each keep their own.

        Parameters
        ----------
        values : ndarray of float32, shape (K, 3)
        bits : int
            Mantissa bits, 1 to 24.

        Returns
        -------
        ndarray of uint32, shape (K, 3)
            The encoded words (kept as integers: some are NaN patterns as float32).
        """
        rows = _meshopt().encode_filter_exp(np.ascontiguousarray(values, np.float32), bits, "SharedComponent")
        return np.ascontiguousarray(rows).view(np.uint32).reshape(values.shape)

    @staticmethod
    def exponential_filter_decoded(rows: NDArray[np.uint32]) -> NDArray[np.float32]:
        """What a player decodes from :meth:`exponential_filter` words ``(K, 3)``: the same floats the
        JavaScript decoder gives (a mantissa times a power of two, exact in float32), shape (K, 3)."""
        back = _Blob._played(np.ascontiguousarray(rows).view(np.uint8).reshape(len(rows), 12), "EXPONENTIAL")
        return back.view("<f4").reshape(rows.shape).astype(np.float32)

    @staticmethod
    def _played(raw: NDArray[np.uint8], filt: str) -> NDArray[np.uint8]:
        """Rows ``raw`` (n, stride) of a filter's output as a player's decoder gives them back (through
        the attribute codec, as the file stores them), same shape."""
        mo = _meshopt()
        back = mo.decode_gltf_buffer(mo.encode_gltf_buffer(raw, "ATTRIBUTES"), len(raw), raw.shape[1], "ATTRIBUTES",
                                     filt)
        return np.ascontiguousarray(back).view(np.uint8).reshape(raw.shape)

    @staticmethod
    def quaternion_filter_decoded(values: NDArray[np.float64], bits: int = 16) -> NDArray[np.float64]:
        """What a player gets back from :meth:`quaternion_filter` of ``values`` (..., 4): the decoder's
        normalized shorts through glTF's decoding, same shape (the filter may flip a sign)."""
        rows = _Blob.quaternion_filter(values, bits)
        shorts = _Blob._played(rows.view(np.uint8).reshape(len(rows), 8), "QUATERNION").view("<i2")
        return dequantize(shorts.reshape(values.shape))


def _rest_world(kclip: KeyframedClip, scale: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Bind-pose world rotation matrices (J, 3, 3) and positions (J, 3) in metres."""
    sk = kclip.skeleton
    rest = Clip(sk, kclip.fps, sk.rest_rotations[None], sk.offsets[None] * scale)
    world_rot, world_pos = kinematics.world_transforms(rest)
    return rot.to_matrix(world_rot[0]), world_pos[0]


def _inverse_bind_matrices(rmat: NDArray[np.float64], pos: NDArray[np.float64],
                           dequantize: NDArray[np.float64] | None = None) -> NDArray[np.float32]:
    """Column-major 4x4 inverses of rigid transforms ``[R | p]``, shape (J, 16), exact last row.

    ``dequantize`` (4, 4), the quantized mesh's integer-to-metres transform, is folded in on the
    right: a skinned mesh's own node transform is ignored (glTF 2.0, skins), so this is where
    KHR_mesh_quantization's dequantization of a skinned mesh goes.
    """
    J = rmat.shape[0]
    inv = np.zeros((J, 4, 4))
    rt = np.swapaxes(rmat, 1, 2)
    inv[:, :3, :3] = rt
    inv[:, :3, 3] = -np.einsum("jab,jb->ja", rt, pos)
    inv[:, 3, 3] = 1.0
    if dequantize is not None:
        inv = inv @ dequantize
    return np.swapaxes(inv, 1, 2).reshape(J, 16).astype(np.float32)


def _varies(values: NDArray[np.float32]) -> NDArray[np.bool_]:
    """Per joint: does the float32 channel ``(K, J, C)`` change between keys?"""
    return np.any(values != values[:1], axis=(0, 2))


def quantize_rotations(q: NDArray[np.float64]) -> NDArray[np.int16]:
    """Unit quaternions ``(..., 4)`` as normalized shorts (glTF: ``c = round(f * 32767)``)."""
    return np.round(np.clip(q, -1.0, 1.0) * 32767.0).astype(np.int16)


def dequantize(q: NDArray[np.int16]) -> NDArray[np.float64]:
    """glTF's decoding of normalized shorts: ``max(c / 32767, -1)``."""
    return np.maximum(q / 32767.0, -1.0)


def arms(kclip: KeyframedClip, scale: float,
         rest_pos: NDArray[np.float64] | None = None) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per joint, the distance (metres) from its origin to its farthest descendant in the rest pose, and
    the mean distance to its descendants, shapes (J,) and (J,) (0 for a joint without descendants).

    ``rest_pos`` (J, 3): the rest pose's world positions in metres when the caller has them
    (:class:`Rig`), else computed.
    """
    pos = _rest_world(kclip, scale)[1] if rest_pos is None else rest_pos
    parents = kclip.skeleton.parents
    farthest = np.zeros(len(parents))
    total = np.zeros(len(parents))
    count = np.zeros(len(parents))
    # Children follow parents: walk up from each joint, charging every ancestor with its distance.
    for j in range(len(parents)):
        a = int(parents[j])
        while a >= 0:
            d = float(np.linalg.norm(pos[j] - pos[a]))
            farthest[a] = max(farthest[a], d)
            total[a] += d
            count[a] += 1
            a = int(parents[a])
    return farthest, np.divide(total, count, out=np.zeros_like(total), where=count > 0)


def _interp(frames: NDArray[np.float64], values: NDArray[np.float64], lo: NDArray[np.int64],
            hi: NDArray[np.int64], rotation: bool) -> NDArray[np.float64]:
    """Per (key, joint): ``values`` interpolated between keys ``lo`` and ``hi`` (K, J) at each key's frame."""
    K, J = lo.shape
    at = np.broadcast_to(np.arange(K)[:, None], (K, J))
    cols = np.broadcast_to(np.arange(J)[None, :], (K, J))
    return _interp_at(frames, values, at, cols, lo, hi, rotation)


def _interp_at(frames: NDArray[np.float64], values: NDArray[np.float64], at: NDArray[np.int64],
               cols: NDArray[np.int64], lo: NDArray[np.int64], hi: NDArray[np.int64],
               rotation: bool) -> NDArray[np.float64]:
    """Joint ``cols``'s track of ``values`` (K, J, C) interpolated between its keys ``lo`` and ``hi`` at
    key ``at``'s frame; the index arrays share one shape ``S``, the result is ``(*S, C)``. Each value
    is computed on its own, so a subset of pairs gives the same bits as the whole grid."""
    a, b = values[lo, cols], values[hi, cols]
    span = frames[hi] - frames[lo]
    u = np.clip((frames[at] - frames[lo]) / np.where(span > 0, span, 1.0), 0.0, 1.0)
    if rotation:
        return rot.slerp(a, b, u)
    return a + (b - a) * u[..., None]


def _error(ref: NDArray[np.float64], got: NDArray[np.float64], rotation: bool) -> NDArray[np.float64]:
    """Rotation: ``sin(theta/2)`` of the angle between; else the distance; shape ``ref.shape[:-1]``.

    Quaternions are compared by direction: a decoded short or a rounded node value is unit only to
    ~2e-5, and an unnormalized dot product would count that as a 0.4-degree turn.
    """
    if rotation:
        dot = np.abs(np.sum(ref * got, axis=-1))
        dot /= np.linalg.norm(ref, axis=-1) * np.linalg.norm(got, axis=-1)
        return np.sqrt(np.maximum(0.0, 1.0 - np.minimum(dot, 1.0) ** 2))
    return np.linalg.norm(ref - got, axis=-1)


def thin(frames: NDArray[np.float64], ref: NDArray[np.float64], stored: NDArray[np.float64],
         budget: NDArray[np.float64], rotation: bool, first: NDArray[np.float64] | None = None) -> NDArray[np.bool_]:
    """Greedy per-joint key removal: which keys each joint's track keeps.

    A key goes when interpolating the track's kept neighbours (slerp or lerp of the ``stored``
    values) stays within ``budget`` of ``ref`` at every key between them; each round removes the
    keys whose removal costs least among their kept neighbours (never two neighbours at once), so
    a round is a few vectorised passes over (K, J) and rounds stop when nothing more can go.

    Parameters
    ----------
    frames : ndarray, shape (K,)
        Key frames, increasing.
    ref, stored : ndarray, shape (K, J, C)
        Exact values and the values as the file stores them (quantized).
    budget : ndarray, shape (J,)
        Largest error per joint, in the unit of :func:`_error`; 0 keeps every key.
    rotation : bool
    first : ndarray, shape (K, J), optional
        :func:`_first_costs` of these values, when the caller has them: the first round's costs.

    Returns
    -------
    kept : ndarray of bool, shape (K, J)
        True at the first and last key of every track.
    """
    K, J = ref.shape[:2]
    kept = np.ones((K, J), bool)
    if K <= 2 or not np.any(budget > 0):
        return kept
    # Each joint's track is thinned on its own (costs and ties look only along its column), so a round
    # works on the columns still losing keys: a column that lost none would lose none again. A key's cost
    # depends only on its kept neighbours and the keys between them, so a round measures again only the
    # keys next to one the last round dropped (``stale``) and keeps the others' costs.
    active = np.nonzero(budget > 0)[0]
    cost = np.zeros((K, J)) if first is None else first.copy()
    stale = np.full((K, J), first is None)
    for _ in range(_MAX_ROUNDS):
        if not len(active):
            break
        sub, sub_cost, sub_stale = kept[:, active], cost[:, active], stale[:, active]
        lost = _thin_round(frames, ref[:, active], stored[:, active], budget[active], sub, rotation,
                           sub_cost, sub_stale)
        kept[:, active], cost[:, active], stale[:, active] = sub, sub_cost, sub_stale
        active = active[lost]
    return kept


def _thin_round(frames: NDArray[np.float64], ref: NDArray[np.float64], stored: NDArray[np.float64],
                budget: NDArray[np.float64], kept: NDArray[np.bool_], rotation: bool,
                cost: NDArray[np.float64], stale: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """One round of :func:`thin` on tracks ``(K, n)``: drops keys from ``kept`` in place; which tracks lost one.

    ``cost`` (K, n) holds each kept key's cost, measured again where ``stale`` (K, n); both are updated
    in place for the next round (``stale``: the kept neighbours of the keys this round dropped).
    """
    around = _Around.of(kept)
    _update_costs(frames, ref, stored, kept, rotation, cost, stale, around)
    gone = _drop_minima(kept, cost, budget, around)
    kept &= ~gone
    stale[...] = around.next_to(gone)
    return np.asarray(gone.any(axis=0))


class _Around(NamedTuple):
    """Per key and track of a kept-key mask (K, n), shapes (K, n): the kept key at or before it (-1 if
    none), at or after it (K if none), strictly before it and strictly after it."""

    at_or_before: NDArray[np.int64]
    at_or_after: NDArray[np.int64]
    prev: NDArray[np.int64]
    nxt: NDArray[np.int64]

    @classmethod
    def of(cls, kept: NDArray[np.bool_]) -> _Around:
        K, J = kept.shape
        before, after = _kept_at_or_before(kept), _kept_at_or_after(kept)
        return cls(before, after, np.vstack([np.full((1, J), -1), before[:-1]]),
                   np.vstack([after[1:], np.full((1, J), K)]))

    def widened(self, n: int) -> _Around:
        """The same for ``n`` tracks sharing one mask (this one's single column)."""
        return _Around(*(np.repeat(a, n, axis=1) for a in self))

    def next_to(self, gone: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """The kept keys (K, n) next to a key ``gone`` drops from the mask this describes: their spans
        change. (Never two neighbours go at once, so they are still kept.)"""
        out = np.zeros(gone.shape, bool)
        g, gj = np.nonzero(gone)
        out[self.prev[g, gj], gj] = True
        out[self.nxt[g, gj], gj] = True
        return out


def _update_costs(frames: NDArray[np.float64], ref: NDArray[np.float64], stored: NDArray[np.float64],
                  kept: NDArray[np.bool_], rotation: bool, cost: NDArray[np.float64],
                  stale: NDArray[np.bool_], around: _Around) -> None:
    """Each kept key's cost (K, n), in place where ``stale``: the largest error, at any key between its kept
    neighbours, of interpolating those neighbours across it (0 at a track's ends and at dropped keys).
    ``around`` describes ``kept``."""
    K, J = kept.shape
    if kept.all():
        if stale.any():  # else the caller has them (thin's ``first``)
            cost[...] = _first_costs(frames, ref, stored, rotation)
        return
    cols = np.broadcast_to(np.arange(J)[None, :], (K, J))
    prev, nxt = around.prev, around.nxt
    # A kept key's removal joins its neighbours: its own error, and that of the dropped keys around it.
    a, b = around.at_or_before, around.at_or_after
    lo_a, hi_b = prev[a, cols], nxt[b, cols]
    lo_a_ok, hi_b_ok = (lo_a >= 0), (hi_b < K)
    cost[stale] = 0.0
    # Errors are computed only where a stale cost reads them: each value on its own, so the same bits
    # as over the whole (K, J) grid.
    # the key k (dropped or kept) seen from removing a (its kept key at or before): span prev(a)..b
    b_for_a = np.where(kept, nxt, b)
    k, j = np.nonzero(lo_a_ok & (b_for_a < K) & stale[a, cols])
    e_a = _error(ref[k, j], _interp_at(frames, stored, k, j, lo_a[k, j], b_for_a[k, j], rotation), rotation)
    np.maximum.at(cost, (a[k, j], j), e_a)
    # ... and from removing b (its kept key after, for a dropped key): span a..next(b)
    k, j = np.nonzero(~kept & hi_b_ok & stale[b, cols])
    e_b = _error(ref[k, j], _interp_at(frames, stored, k, j, a[k, j], hi_b[k, j], rotation), rotation)
    np.maximum.at(cost, (b[k, j], j), e_b)


def _drop_minima(kept: NDArray[np.bool_], cost: NDArray[np.float64], budget: NDArray[np.float64],
                 around: _Around) -> NDArray[np.bool_]:
    """The kept interior keys (K, n) to drop this round: those within their track's ``budget`` (n,) whose
    cost is a local minimum among their kept neighbours, so never two neighbours at once. ``around``
    describes ``kept``."""
    K, J = kept.shape
    cols = np.broadcast_to(np.arange(J)[None, :], (K, J))
    prev, nxt = around.prev, around.nxt
    interior = kept & (prev >= 0) & (nxt < K)
    ok = interior & (cost <= budget[None, :]) & (budget[None, :] > 0)
    if not ok.any():
        return ok
    # Ties go by the parity of the key's rank among the kept ones (neighbours differ in it), so a run of
    # equal costs loses every other key.
    p, n = np.maximum(prev, 0), np.minimum(nxt, K - 1)
    par = np.cumsum(kept, axis=0) % 2
    beaten = np.zeros((K, J), bool)
    for q, valid in ((p, prev >= 0), (n, nxt < K)):
        cq, pq = cost[q, cols], par[q, cols]
        beaten |= ok[q, cols] & valid & ((cq < cost) | ((cq == cost) & (pq < par)))
    return ok & ~beaten


class _SharedPart(NamedTuple):
    """The tracks of one path in a set :func:`thin_together` thins: their values (K, n, C), budgets (n,)
    and :func:`_update_costs`' cost cache and stale marks (K, n)."""

    rotation: bool
    ref: NDArray[np.float64]
    stored: NDArray[np.float64]
    budget: NDArray[np.float64]
    cost: NDArray[np.float64]
    stale: NDArray[np.bool_]


def thin_together(frames: NDArray[np.float64], values: dict[str, NDArray[np.float64]],
                  stored: dict[str, NDArray[np.float64]], budgets: dict[str, NDArray[np.float64]],
                  members: list[tuple[str, int]], mask: NDArray[np.bool_],
                  pinned: NDArray[np.bool_] | None = None) -> NDArray[np.bool_]:
    """A key set shared by several tracks, thinned for all of them at once as :func:`thin` thins one.

    Sharing unites key sets, and keys two tracks dropped differently come back in both, where one
    of two neighbouring keys may do for every track of the set. A key goes when every member stays
    within its budget: the set's cost of a key is the largest ``cost / budget`` over the members.

    Parameters
    ----------
    frames : ndarray, shape (K,)
        Key frames, increasing.
    values, stored : dict of path -> ndarray, shape (K, J, C)
        Exact and stored values, as :func:`channel_keys` has them.
    budgets : dict of path -> ndarray, shape (J,)
    members : list of (path, joint)
        The tracks sharing the set; every one within its budget on ``mask``.
    mask : ndarray of bool, shape (K,)
        The set, holding the first and last key.
    pinned : ndarray of bool, shape (K,), optional
        Keys that stay whatever they cost.

    Returns
    -------
    kept : ndarray of bool, shape (K,)
        A subset of ``mask`` on which every member stays within its budget.
    """
    K = len(frames)
    kept = mask.copy()[:, None]
    parts = []
    for path in dict.fromkeys(p for p, _ in members):
        idx = np.array([j for p, j in members if p == path], np.int64)
        parts.append(_SharedPart(path == "rotation", values[path][:, idx], stored[path][:, idx],
                                 budgets[path][idx], np.zeros((K, idx.size)), np.ones((K, idx.size), bool)))
    for _ in range(_MAX_ROUNDS):
        worst = np.zeros((K, 1))
        around = _Around.of(kept)
        for part in parts:
            n = part.budget.size
            _update_costs(frames, part.ref, part.stored, np.repeat(kept, n, axis=1), part.rotation, part.cost,
                          part.stale, around.widened(n))
            # a zero budget keeps every key that is off at all
            ratio = np.divide(part.cost, part.budget, out=np.where(part.cost > 0, np.inf, 0.0),
                              where=part.budget > 0)
            np.maximum(worst, ratio.max(axis=1, keepdims=True), out=worst)
        if pinned is not None:
            worst[pinned] = np.inf
        gone = _drop_minima(kept, worst, np.ones(1), around)
        if not gone.any():
            break
        kept &= ~gone
        moved = around.next_to(gone)
        for part in parts:
            part.stale[...] = moved
    return kept[:, 0]


def _first_costs(frames: NDArray[np.float64], ref: NDArray[np.float64], stored: NDArray[np.float64],
                 rotation: bool) -> NDArray[np.float64]:
    """:func:`_thin_round`'s costs (K, J) while every key is kept: each interior key's error when its
    two neighbours are interpolated across it, 0 at the ends.

    The same per-element arithmetic as the general case (:func:`_interp_at` with ``lo = k - 1``,
    ``hi = k + 1``), on contiguous slices instead of gathered pairs: the same bits, without the
    index arrays (the first round is most of the thinning of a long clip).
    """
    K, J = ref.shape[:2]
    cost = np.zeros((K, J))
    if K < 3:
        return cost
    lo, at, hi = frames[:-2], frames[1:-1], frames[2:]
    span = hi - lo
    u = np.clip((at - lo) / np.where(span > 0, span, 1.0), 0.0, 1.0)
    u = np.broadcast_to(u[:, None], (K - 2, J))
    a, b = stored[:-2], stored[2:]
    got = rot.slerp(a, b, u) if rotation else a + (b - a) * u[..., None]
    cost[1:-1] = _error(ref[1:-1], got, rotation)
    return cost


def _add_channels(blob: _Blob, anim: Any, times: dict[bytes, int], path: str, stored: NDArray[Any],
                  joints: list[int], kept: NDArray[np.bool_] | None, ctype: int, frames: NDArray[np.float64],
                  fps: float, tangents: NDArray[np.float32] | None = None, dry: int = 0,
                  nodes: list[int] | None = None, kind: str | None = None) -> None:
    """One sampler per joint in ``joints``, outputs in ``path``'s buffer view (joint-major; ``kind``'s
    when given: filtered rows, :data:`_KINDS`).

    ``kept`` (K, J) says which keys each track keeps (None: all); tracks with the same key set
    share one time accessor (``times``, by the key set's bytes). With ``tangents`` ``(2, K, J, C)``
    (in, out) the samplers are CUBICSPLINE and each key's output is in-tangent, value, out-tangent.
    With ``dry`` (the every-frame estimate) every track has ``dry`` keys and no data is kept.
    ``nodes`` maps joints to the nodes the channels target (default: joint ``j`` is node ``j``).
    """
    lib = blob.lib
    C = stored.shape[-1]
    type_ = {3: "VEC3", 4: "VEC4"}[C]
    normalized = True if ctype != _FLOAT else None
    for j in joints:
        if dry:
            mask_key, count = b"dry", dry
            t_rows: Any = (dry, 4)
            out_rows: Any = (dry, C * stored.itemsize)
            t_lo, t_hi = 0.0, float(np.float32((dry - 1) / fps))
        else:
            sel = np.arange(len(frames)) if kept is None else np.nonzero(kept[:, j])[0]
            mask_key = sel.tobytes()
            t_rows = (frames[sel] / fps).astype(np.float32)
            t_lo, t_hi = float(t_rows[0]), float(t_rows[-1])
            if tangents is None:
                out_rows, count = stored[sel, j], len(sel)
            else:
                per_key = np.stack([tangents[0][sel, j], stored[sel, j], tangents[1][sel, j]], axis=1)
                out_rows, count = per_key.reshape(3 * len(sel), C), 3 * len(sel)
        if mask_key not in times:
            n = dry or len(t_rows)
            # float32 bounds as their shortest decimals: the validator compares them as float32
            bounds = np.array([t_lo, t_hi], np.float32)
            times[mask_key] = blob.accessor("time", t_rows, _FLOAT, n, "SCALAR", min=_short(bounds[:1]),
                                            max=_short(bounds[1:]))
        out = blob.accessor(kind or path, out_rows, ctype, count, type_, normalized=normalized)
        interp = None if tangents is None else "CUBICSPLINE"  # LINEAR is the default: left out
        anim.samplers.append(lib.AnimationSampler(input=times[mask_key], output=out, interpolation=interp))
        anim.channels.append(
            lib.AnimationChannel(sampler=len(anim.samplers) - 1,
                                 target=lib.AnimationChannelTarget(node=j if nodes is None else nodes[j], path=path))
        )


#: Bits a rotation component keeps in the meshopt QUATERNION filter when every pose key is kept exactly
#: (``channel_tolerance=0``). Fewer bits compress better (01_01: 26,492 bytes at 16, 24,892 at 14, 23,484
#: at gltfpack's 12), but errors add up along a chain: at 14 a 12-joint chain already plays 1.9e-4 of its
#: height off ``sample()`` in three.js, beyond the 1e-4 this writer holds such files to.
MESHOPT_ROTATION_BITS = 16
#: Fewest bits :func:`meshopt_rotation_bits` tries: the filter's own lower limit. gltfpack keeps 12
#: (``-ar 12``) on every track; on 01_01 the budgets give 6 bits to the fingers, 7 to the hands and
#: toes, 11 to the hips, spine and thighs (22,952 -> 20,972 bytes against 12 bits everywhere).
MESHOPT_MIN_ROTATION_BITS = 4


def meshopt_rotation_bits(ref: NDArray[np.float64], node_values: NDArray[np.float64], budget: NDArray[np.float64],
                          joints: list[int], prefix: Prefix | None,
                          decoded: NDArray[np.float64] | None = None) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Per joint, the fewest QUATERNION filter bits (:data:`MESHOPT_MIN_ROTATION_BITS` to 16) at which
    its track stays within its ``budget`` (J,) at every key, and the values a player decodes at
    those bits, shape of ``node_values``.

    Under meshopt no key is dropped, so the rounding may take a track's whole budget: the same bound
    per track as a file without meshopt, where dropped keys spend it. The filter stores each
    quaternion's scale with it (the decoder reads it from the fourth component), so tracks of one
    buffer view may each keep their own number of bits.

    Parameters
    ----------
    ref : ndarray, shape (K, J, 4)
        The exact rotations, in the clip's joint space.
    node_values : ndarray, shape (K, J, 4)
        The same as the nodes store them (:func:`to_node`).
    decoded : ndarray, shape (K, J, 4), optional
        ``node_values`` as decoded at 16 bits, when the caller has them (updated in place).

    Returns
    -------
    bits : ndarray of int, shape (J,)
        16 for the joints not in ``joints``.
    decoded : ndarray, shape (K, J, 4)
    """
    J = node_values.shape[1]
    bits = np.full(J, MESHOPT_ROTATION_BITS)
    if decoded is None:
        decoded = _Blob.quaternion_filter_decoded(node_values, MESHOPT_ROTATION_BITS)
    pending = np.asarray(joints, np.int64)
    for b in range(MESHOPT_MIN_ROTATION_BITS, MESHOPT_ROTATION_BITS):
        if not len(pending):
            break
        trial = _Blob.quaternion_filter_decoded(node_values[:, pending], b)
        err = _error(ref[:, pending], from_node(_pick(prefix, pending), "rotation", trial), True).max(axis=0)
        ok = err <= budget[pending]
        bits[pending[ok]] = b
        decoded[:, pending[ok]] = trial[:, ok]
        pending = pending[~ok]
    return bits, decoded


#: Mantissa bits the EXPONENTIAL filter may keep: its own range (gltfpack keeps 16 for translations, ``-at 16``).
MESHOPT_MAX_VECTOR_BITS = 24
MESHOPT_MIN_VECTOR_BITS = 4
#: Share of a translation track's budget its rounding may take. A rotation's or a scale's rounding moves
#: a joint's descendants in proportion to their distance from it (their budgets charge that lever), a
#: translation's moves every one of them by the whole error: with the whole budget the 30 fps clip 16_01
#: (0.13 cm mean error) rose 9%; with a quarter the mean is within 1.0% of exact translations on 05_06,
#: 01_01, 16_01 and 16_11, and 85-90% of the bytes saved remain (16_01: 16,072 -> 15,856 bytes, whole
#: budget: 15,820).
MESHOPT_TRANSLATION_SHARE = 0.25
#: JSON a filtered view costs beyond an unfiltered one (``"filter":"EXPONENTIAL",``); a path whose
#: tracks the filter shrinks by less keeps them unfiltered (RiggedSimple's 4-key tracks: 44 bytes more).
_EXP_FILTER_JSON = 24


#: Share of the playback's own mean error (``metadata[MEAN_ERROR_ESTIMATE]``, which the compression sets)
#: that a dropped per-channel key may cause, where that is more than ``channel_tolerance``: no dropped key
#: moves its track's descendants further on average than the playback is off on average already (a mean
#: against a mean: :meth:`Levers.budgets` with ``mean=True``). On the 27 CMU clips (benchmarks/RESULTS.md):
#: 24 of 27 at <= 0.5x gltfpack's mean error at equal bytes (measured before :func:`channel_keys` chose
#: key sets for all tracks at once, which made it 25), the mean error at most 5.1% above the same
#: share held at the farthest descendant (131_03), median 0.1%. Held there, 0.5 / 1 / 1.5 gave 21 / 22 / 26
#: of 27 at up to 0.5% / 8.1% / 20.7% more error (08_01_daz at 1.5: 3.53 -> 4.26 cm for 100 bytes, its
#: root translation); the mean bound at 1.5 for rotations only, 26 of 27 at up to 12.4% (131_03).
#: The floor is a farthest-descendant bound and this a mean one, so a clip whose estimate is just above
#: ``channel_tolerance`` gets rotation budgets lever / arm (about 1-2x) looser than one just below it.
THINNING_ERROR_SHARE = 1.0
#: The same for the meshopt filters' rounding, which is off at every key rather than between two: 0.15
#: takes 05_06's file 19,276 -> 18,688 bytes at 2.250 -> 2.261 cm (a uniform 2x budget instead: the same
#: file, but the 30 fps clip 16_01 31% further off).
MESHOPT_ERROR_SHARE = 0.15


def error_tolerance(kclip: KeyframedClip, channel_tolerance: float, share: float) -> float:
    """The tolerance (fraction of body height) a track is held to: ``channel_tolerance``, or ``share`` of
    the playback's mean error where the compression recorded it
    (:data:`~mocapcompress.model.MEAN_ERROR_ESTIMATE`) and that is larger.

    A clip played 2 cm off on average gains nothing from tracks held to 1.7 mm; one played 1 mm off
    (the 30 fps clip 16_01) keeps ``channel_tolerance``, as does a clip read from a file.
    """
    estimate = kclip.metadata.get(MEAN_ERROR_ESTIMATE)
    if not isinstance(estimate, int | float) or not np.isfinite(estimate) or estimate <= 0:
        return channel_tolerance
    return max(channel_tolerance, share * float(estimate))


def meshopt_vector_bits(path: str, ref: NDArray[np.float64], node_values: NDArray[np.float32],
                        budget: NDArray[np.float64], joints: list[int],
                        prefix: Prefix | None) -> tuple[dict[int, NDArray[np.uint32]], NDArray[np.float32]]:
    """Per track of ``joints``, the EXPONENTIAL filter words with the fewest mantissa bits at which it
    stays within its ``budget`` at every key (a translation within :data:`MESHOPT_TRANSLATION_SHARE`
    of it), and the values a player decodes from them.

    The translation and scale counterpart of :func:`meshopt_rotation_bits`, whose rounding may take a
    track's whole budget (meshopt drops no key). A track no bit count holds (a budget of zero) keeps
    its float32 values, and so do all of ``path``'s tracks when the filter would save less than the
    JSON it costs (:data:`_EXP_FILTER_JSON`).

    Parameters
    ----------
    path : {"translation", "scale"}
    ref : ndarray, shape (K, J, 3)
        The exact values, in the clip's joint space (metres for translations).
    node_values : ndarray of float32, shape (K, J, 3)
        The same as the nodes store them (:func:`to_node`).
    budget : ndarray, shape (J,)
        Each track's largest error (:func:`track_budgets`).
    joints : list of int
        The animated tracks.
    prefix : Prefix or None
        Static transforms folded into the clip's values (:func:`to_node`).

    Returns
    -------
    words : dict of int -> ndarray of uint32, shape (K, 3)
        Per filtered joint, its encoded words.
    decoded : ndarray of float32, shape (K, J, 3)
        ``node_values`` with each filtered track replaced by what a player decodes.
    """
    words: dict[int, NDArray[np.uint32]] = {}
    decoded = node_values.copy()
    bound = budget * (MESHOPT_TRANSLATION_SHARE if path == "translation" else 1.0)
    for j in joints:  # a loop over tracks (a root translation, a few with BVH's six channels), not frames
        v = node_values[:, j]
        if not bound[j] > 0:
            continue
        for b in range(MESHOPT_MIN_VECTOR_BITS, MESHOPT_MAX_VECTOR_BITS + 1):
            enc = _Blob.exponential_filter(v, b)
            back = _Blob.exponential_filter_decoded(enc)
            got = from_node(_pick(prefix, np.array([j])), path, back[:, None].astype(np.float64))[:, 0]
            if _error(ref[:, j], got, False).max() <= bound[j]:
                words[j], decoded[:, j] = enc, back
                break
    if words:
        mo, js = _meshopt(), sorted(words)
        plain = mo.encode_gltf_buffer(np.ascontiguousarray(node_values[:, js]).view(np.uint8).reshape(-1, 12),
                                      "ATTRIBUTES")
        packed = mo.encode_gltf_buffer(np.stack([words[j] for j in js], axis=1).view(np.uint8).reshape(-1, 12),
                                       "ATTRIBUTES")
        if len(plain) - len(packed) <= _EXP_FILTER_JSON:
            return {}, node_values.copy()
    return words, decoded


def _pick(prefix: Prefix | None, idx: NDArray[np.int64]) -> Prefix | None:
    """``prefix`` for the joints ``idx`` only."""
    return None if prefix is None else (prefix[0][idx], prefix[1][idx], prefix[2][idx])


#: KHR_mesh_quantization: integer vertex attributes (a required extension).
_MESH_QUANTIZATION = "KHR_mesh_quantization"


def _figure(kclip: KeyframedClip, pos: NDArray[np.float64]) -> Any:
    """The figure mesh in the bind pose (:func:`mocapcompress.figure.bone_figure`)."""
    parents = kclip.skeleton.parents
    min_length = max(skeleton_extent(pos) * 5e-3, 1e-6)
    figure = bone_figure(parents, pos, BoneStyle.SLIM, min_length)
    if not len(figure):
        # glTF accessors cannot be empty: a skeleton with no bone long enough gets a marker at its first root.
        root = int(np.nonzero(parents < 0)[0][0])
        figure = octahedron(pos[root], max(min_length, 0.05), root, BoneStyle.SLIM)
    return figure


#: Decimal places of a node's rotation beside quantized channels: within 5e-7 a component, a 60th of the
#: normalized-short step (1 / 32767) the channels store, where the shortest float32 form takes up to 12
#: characters (``0.00033833238``); on a 57-joint figure (02_01_daz) the nodes' JSON is 1.3 KB smaller.
NODE_ROTATION_DECIMALS = 6


def node_rotations(q: NDArray[np.float32]) -> NDArray[np.float32]:
    """Unit quaternions ``(J, 4)`` rounded to :data:`NODE_ROTATION_DECIMALS` places, as float32 (whose
    shortest decimal form is then the rounded one). The norm moves by at most 1e-6, far inside
    what players and the validator accept (0.00769)."""
    return np.round(q.astype(np.float64), NODE_ROTATION_DECIMALS).astype(np.float32)


#: Bits of a quantized figure position (gltfpack's default, ``-vp 14``): a 0.1 mm grid on a 1.7 m
#: figure, a drawing of the bones; 16 bits cost the meshopt files 100-125 bytes more (05_06, 01_01).
POSITION_BITS = 14


def quantize_positions(points: NDArray[np.float64]) -> tuple[NDArray[np.uint16], NDArray[np.float64]]:
    """Vertex positions ``(V, 3)`` as unsigned shorts of :data:`POSITION_BITS` bits on one grid for all
    axes, and the (4, 4) matrix taking them back to metres (``p = scale q + origin``): each coordinate
    within ``extent / (2 (2**POSITION_BITS - 1))`` of its own (0.05 mm on a 1.7 m figure)."""
    lo = points.min(axis=0)
    extent = float((points.max(axis=0) - lo).max())
    step = extent / float(2**POSITION_BITS - 1) if extent > 0 else 1.0
    q = np.round((points - lo) / step).astype(np.uint16)
    m = np.diag([step, step, step, 1.0])
    m[:3, 3] = lo
    return q, m


def _meshopt_order(points: NDArray[np.float64], owners: NDArray[np.int64], tris: NDArray[np.int64],
                   qpos: NDArray[np.uint16] | None) -> tuple[NDArray[np.float64], NDArray[np.int64],
                                                             NDArray[np.int64], NDArray[np.uint16] | None]:
    """The figure's triangles in the order a GPU's vertex cache likes and its vertices in the order
    those first use them (meshoptimizer's ``reorderMesh``, as gltfpack does before compressing): the
    index codec stores such a list in fewer bytes (the 05_06 file 104 bytes smaller). The same mesh: every
    triangle keeps its corners and winding. ``points`` (V, 3), ``owners`` (V,), ``tris`` (T, 3), ``qpos`` (V, 3)."""
    V = len(owners)
    indices, remap, used = _meshopt().reorder_mesh(tris.astype(np.uint32).ravel(), True, False)
    if used != V:  # pragma: no cover - every vertex of the figure is in a triangle
        return points, owners, tris, qpos
    old = np.empty(V, np.int64)
    old[remap] = np.arange(V)  # new vertex i is old vertex old[i]
    return points[old], owners[old], indices.reshape(-1, 3).astype(np.int64), None if qpos is None else qpos[old]


def _add_mesh(blob: _Blob, gltf: Any, kclip: KeyframedClip, figure: Any, qpos: NDArray[np.uint16] | None) -> int:
    """The figure mesh, positions float32 or (KHR_mesh_quantization) ``qpos``, the unsigned shorts
    of :func:`quantize_positions` (V, 3); returns the mesh index."""
    lib = blob.lib
    points, owners, tris = figure.points, figure.joints, figure.triangles
    V = len(points)
    if blob.meshopt:
        points, owners, tris, qpos = _meshopt_order(points, owners, tris, qpos)
    if qpos is not None:
        # 6 bytes padded to 8: vertex attribute elements start on 4-byte boundaries
        pos_bytes = np.zeros((V, 8), np.uint8)
        pos_bytes[:, :6] = qpos.astype("<u2").view(np.uint8).reshape(V, 6)
        lo: list[float] | list[int] = [int(v) for v in qpos.min(axis=0)]
        hi: list[float] | list[int] = [int(v) for v in qpos.max(axis=0)]
        pos_type = _USHORT
    else:
        verts = points.astype(np.float32)
        pos_bytes = verts.astype("<f4").view(np.uint8).reshape(V, 12)
        pos_type, lo, hi = _FLOAT, _short(verts.min(axis=0)), _short(verts.max(axis=0))
    jtype, jdt = (_UBYTE, np.uint8) if kclip.num_joints <= 256 else (_USHORT, np.uint16)
    joints = np.zeros((V, 4), jdt)
    joints[:, 0] = owners
    weights = np.zeros((V, 4), np.uint8)
    weights[:, 0] = 255  # normalized: exactly 1.0
    # meshopt's TRIANGLES mode stores 2- or 4-byte indices only
    small = V <= 255 and not blob.meshopt
    itype, idt = (_UBYTE, np.uint8) if small else ((_USHORT, np.uint16) if V <= 65535 else (_UINT, np.uint32))
    # One interleaved vertex view (byteStride set, as glTF requires for shared vertex views): one bufferView
    # (and one meshopt stream) instead of three.
    rows = np.concatenate([pos_bytes,
                           joints.astype(joints.dtype.newbyteorder("<")).view(np.uint8).reshape(V, -1),
                           weights], axis=1)
    view, _ = blob.add("vertex", rows)
    at = pos_bytes.shape[1]
    # None leaves the defaults (byteOffset 0, normalized false) out of the JSON
    acc = functools.partial(lib.Accessor, bufferView=view, count=V, type="VEC4", byteOffset=None, normalized=None)
    gltf.accessors += [
        acc(componentType=pos_type, type="VEC3", min=lo, max=hi),
        acc(byteOffset=at, componentType=jtype),
        acc(byteOffset=at + joints.itemsize * 4, componentType=_UBYTE, normalized=True),
    ]
    p_acc, j_acc, w_acc = range(len(gltf.accessors) - 3, len(gltf.accessors))
    i_acc = blob.accessor("indices", tris.astype(idt).ravel(), itype, tris.size, "SCALAR")
    attrs = lib.Attributes(POSITION=p_acc, JOINTS_0=j_acc, WEIGHTS_0=w_acc)
    gltf.meshes.append(lib.Mesh(name="figure", primitives=[lib.Primitive(attributes=attrs, indices=i_acc, mode=4)]))
    return len(gltf.meshes) - 1


def _extras(kclip: KeyframedClip, scale: float, how: str, fmt_extra: dict[str, Any],
            takes: list[KeyframedClip] | None = None) -> dict[str, Any]:
    """``asset.extras``: the source, the compression record, ``mocapcompress:clip`` (the first animation's
    rate, length, keys, unit) and, for several animations, ``mocapcompress:clips`` (one per animation)."""
    meta = kclip.metadata
    out: dict[str, Any] = {}
    for key in ("source", "compress:method"):
        if key in meta:
            out[key] = meta[key]
    if "compress:stats" in meta:
        out["compress:stats"] = compact_stats(meta["compress:stats"])
    out["mocapcompress:clip"] = {
        "fps": kclip.fps,
        "num_frames": kclip.num_frames,
        "keys": kclip.num_keys,
        "metres_per_unit": scale,
        "unit_from": how.split(":", 1)[0],  # the kind of decision; `info` on the source says how
        "source_unit": meta.get("unit"),
    }
    if takes is not None:
        out["mocapcompress:clips"] = [
            {"animation": _take_name(t, i), "fps": t.fps, "num_frames": t.num_frames, "keys": t.num_keys}
            for i, t in enumerate(takes)
        ]
    out.update(fmt_extra)
    return json_value(out)


#: Significant digits of the statistics ``asset.extras`` records: errors are estimates, not data.
_STATS_DIGITS = 4


def compact_stats(stats: Any) -> Any:
    """``compress:stats`` as ``asset.extras`` records it: without the fields other fields give (the
    ``*_cm`` and ``*_pct`` forms of errors, when ``unit`` and ``body_height`` are recorded) and with
    floats rounded to 4 significant digits; about a third of the full record's 1 KB."""
    if not isinstance(stats, dict):
        return stats
    derivable = isinstance(stats.get("unit"), (int, float)) and isinstance(stats.get("body_height"), (int, float))

    def short(v: Any) -> Any:
        if isinstance(v, float) and np.isfinite(v) and v != 0.0:
            return float(f"{v:.{_STATS_DIGITS}g}")
        return v

    def derived(k: str) -> bool:
        base = k.removesuffix("_cm").removesuffix("_pct")
        return derivable and base != k and base in stats

    return {k: short(v) for k, v in stats.items() if not derived(k)}


#: Largest magnitude written (metres or scale factors): float32 holds 3.4e38, JSON min/max must stay finite.
_MAX_FLOAT = 1e30


def _check_finite(kclip: KeyframedClip, scale: float = 1.0) -> None:
    for what, arr, factor in (("rotations", kclip.rotations, 1.0), ("translations", kclip.translations, scale),
                              ("scales", kclip.scales, 1.0), ("offsets", kclip.skeleton.offsets[None], scale),
                              ("rest rotations", kclip.skeleton.rest_rotations[None], 1.0)):
        if arr is None:
            continue
        bad = ~(np.abs(arr * factor) <= _MAX_FLOAT)  # NaN, inf, or beyond float32's range
        if bad.any():
            k, j = np.argwhere(bad)[0][:2]
            name = kclip.skeleton.names[j]
            kind = "a non-finite value" if not np.isfinite(arr[k, j]).all() else f"a value beyond {_MAX_FLOAT:g}"
            at = "" if what in ("offsets", "rest rotations") else f"key {k}, "
            raise MocapError(f"cannot write glTF: {what} has {kind} at {at}joint {name!r}")


def _check_tangents(kclip: KeyframedClip, scale: float) -> None:
    """CUBICSPLINE tangents (2, K, J, C) within :data:`_MAX_FLOAT` too (the reader refuses non-finite outputs)."""
    for what, arr, factor in (("rotation tangents", kclip.rotation_tangents, 1.0),
                              ("translation tangents", kclip.translation_tangents, scale),
                              ("scale tangents", kclip.scale_tangents, 1.0)):
        if arr is None:
            continue
        bad = ~(np.abs(arr * factor) <= _MAX_FLOAT)
        if bad.any():
            _, k, j = np.argwhere(bad)[0][:3]
            raise MocapError(f"cannot write glTF: {what} have a value beyond {_MAX_FLOAT:g} at key {k}, joint "
                             f"{kclip.skeleton.names[j]!r}")


def _check_float32(kclip: KeyframedClip, arrays: dict[str, NDArray[np.float32] | None], tangents: bool = False
                   ) -> None:
    """The values as stored (node space, float32) are finite: the reader refuses a non-finite output.

    Values within :data:`_MAX_FLOAT` can still overflow when a rewritten asset's folded-in parent
    scale is undone (a 1e-30 scale above a joint).
    """
    for what, arr in arrays.items():
        if arr is None:
            continue
        bad = ~np.isfinite(arr)
        if bad.any():
            at = np.argwhere(bad)[0]
            k, j = (at[1], at[2]) if tangents else (at[0], at[1])
            raise MocapError(f"cannot write glTF: the {what} of joint {kclip.skeleton.names[j]!r} at key {k} do not "
                             "fit float32 in the node's own space")


def key_times(kclip: KeyframedClip) -> NDArray[np.float32]:
    """Key times in seconds as float32 (K,), refused unless the reader maps each back to its own frame."""
    times = (kclip.keys / kclip.fps).astype(np.float32)
    frames = times.astype(np.float64) * kclip.fps  # what the reader computes, with the recorded fps
    wrong = (np.round(frames) != kclip.keys) | _off_grid(frames)
    if np.any(wrong) or np.any(np.diff(times) <= 0):
        k = int(np.argmax(wrong)) if np.any(wrong) else int(np.argmax(np.diff(times) <= 0)) + 1
        raise UnsupportedFeatureError(
            f"the clip is too long for float32 key times at {kclip.fps:g} fps: key {k} (frame {int(kclip.keys[k])}) "
            f"would read back as frame {frames[k]:.10g}"
        )
    return times


def check_timeline(kclip: KeyframedClip) -> None:
    """Refuse a take the glTF reader would refuse for its length (before anything is built)."""
    F, J = int(kclip.keys[-1]) + 1, kclip.num_joints
    if F > MAX_FRAMES:
        raise UnsupportedFeatureError(f"the clip's last key is frame {F - 1}: the glTF reader reads at most "
                                      f"{MAX_FRAMES} frames")
    key_times(kclip)
    if kclip.interpolation == "cubic" and kclip.num_keys > 1 and F * J > MAX_DENSE:
        raise UnsupportedFeatureError(f"a CUBICSPLINE animation of {F} frames x {J} joints: the glTF reader "
                                      f"evaluates at most {MAX_DENSE} joint-frames of off-grid or cubic keys")
    too_large = timeline_too_large(F, J)
    if too_large is not None:
        raise UnsupportedFeatureError(f"the glTF reader would refuse the file here: {too_large}")


def _kept_at_or_before(kept: NDArray[np.bool_]) -> NDArray[np.int64]:
    """Per key and track of ``kept`` (K, J): the index of the kept key at or before it, -1 if none, (K, J)."""
    K, J = kept.shape
    return np.maximum.accumulate(np.where(kept, np.broadcast_to(np.arange(K)[:, None], (K, J)), -1), axis=0)


def _kept_at_or_after(kept: NDArray[np.bool_]) -> NDArray[np.int64]:
    """Per key and track of ``kept`` (K, J): the index of the kept key at or after it, K if none, (K, J)."""
    K, J = kept.shape
    idx = np.broadcast_to(np.arange(K)[:, None], (K, J))
    return np.minimum.accumulate(np.where(kept, idx, K)[::-1], axis=0)[::-1]


def _hemisphere_signs(q: NDArray[np.float64], kept: NDArray[np.bool_] | None) -> NDArray[np.float64]:
    """Per key and joint, +1 or -1 (K, J): the signs that put each track's kept keys of ``q`` (K, J, 4)
    in one hemisphere from key to key (+1 where a key is not kept)."""
    K, J = q.shape[:2]
    if kept is None:
        return np.ones((K, J))
    before = _kept_at_or_before(kept)
    prev = np.vstack([np.full((1, J), -1), before[:-1]])  # each key's kept key strictly before
    cols = np.broadcast_to(np.arange(J)[None, :], (K, J))
    # a kept key turns its track over when it lies in the other hemisphere from the kept key before it
    flips = kept & (prev >= 0) & (np.sum(q * q[np.maximum(prev, 0), cols], axis=-1) < 0)
    return np.where(kept & (np.cumsum(flips, axis=0) % 2 == 1), -1.0, 1.0)


def _track_error(frames: NDArray[np.float64], ref: NDArray[np.float64], stored: NDArray[np.float64],
                 kept: NDArray[np.bool_], rotation: bool) -> NDArray[np.float64]:
    """Per joint, the largest :func:`_error` at any key of interpolating only the ``kept`` (K, J) keys, shape (J,)."""
    a, b = _kept_at_or_before(kept), _kept_at_or_after(kept)
    err = _error(ref, _interp(frames, stored, a, b, rotation), rotation)
    return err.max(axis=0)


def _share_key_sets(kept: dict[str, NDArray[np.bool_]], joints: dict[str, list[int]],
                    elem_bytes: dict[str, int], seen: list[NDArray[np.bool_]] | None = None) -> None:
    """Merge tracks' key sets (in place, by union) while that makes the file smaller.

    Each distinct key set costs a time accessor (~100 bytes of JSON and 4 bytes a key), each
    track ``elem_bytes`` per key of its set: greedily merge the two sets whose union saves most.
    ``seen`` collects every set a merge makes (the candidates of :func:`choose_key_sets`).
    """
    tracks = [(path, j) for path in kept for j in joints[path]]
    if not tracks:
        return
    # Tracks with equal key sets start as one set, numbered in the order of their first track.
    rows, first, inverse = np.unique(np.array([kept[p][:, j] for p, j in tracks]), axis=0, return_index=True,
                                     return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty(len(order), np.int64)
    rank[order] = np.arange(len(order))
    members: list[list[tuple[str, int]]] = [[] for _ in order]
    for t, g in zip(tracks, rank[inverse.reshape(-1)], strict=True):
        members[g].append(t)
    if len(members) < 2:
        return
    M = rows[order].copy()
    row = np.array([sum(elem_bytes[p] for p, _ in g) for g in members], np.float64)
    alive = np.ones(len(members), bool)

    def cost(n: NDArray[Any], r: NDArray[Any]) -> NDArray[Any]:
        return n * (r + 4) + _TIME_ACCESSOR_JSON

    Mf = M.astype(np.float32)
    common = Mf @ Mf.T  # |A n B| (whole counts, exact in float32 below 2^24 keys), updated as sets merge
    while alive.sum() > 1:
        n = np.diagonal(common).copy()
        union = n[:, None] + n[None, :] - common  # |A u B| = |A| + |B| - |A n B|, without a (G, G, K) array
        delta = cost(union, row[:, None] + row[None, :]) - cost(n, row)[:, None] - cost(n, row)[None, :]
        pair = alive[:, None] & alive[None, :] & ~np.eye(len(M), dtype=bool)
        delta = np.where(pair, delta, np.inf)
        a, b = (int(x) for x in np.unravel_index(int(np.argmin(delta)), delta.shape))
        if not delta[a, b] < 0:
            break
        M[a] |= M[b]
        row[a] += row[b]
        members[a] += members[b]
        if seen is not None:
            seen.append(M[a].copy())
        alive[b], M[b], row[b] = False, False, 0.0
        Mf[a], Mf[b] = M[a], 0.0
        common[a] = common[:, a] = Mf @ Mf[a]  # only the merged set's row and column change
        common[b] = common[:, b] = 0.0
    for g in np.nonzero(alive)[0]:
        for path, j in members[int(g)]:
            kept[path][:, j] = M[g]


def set_fits(frames: NDArray[np.float64], ref: NDArray[np.float64], stored: NDArray[np.float64],
             sets: NDArray[np.bool_], rotation: bool, budget: NDArray[np.float64],
             pairs: NDArray[np.bool_] | None = None) -> NDArray[np.bool_]:
    """Per key set and track, whether the track stays within its budget on the set: at every key the set
    leaves out, the :func:`_error` of interpolating the track's stored values on the set's keys is at
    most ``budget`` (:func:`_track_error` without the keys a set holds, where playback is the stored
    value whatever the set).

    Parameters
    ----------
    frames : ndarray, shape (K,)
        Key frames, increasing.
    ref, stored : ndarray, shape (K, n, C)
        Exact and stored values of ``n`` tracks.
    sets : ndarray of bool, shape (S, K)
        Key sets, each holding the first and last key.
    rotation : bool
    budget : ndarray, shape (n,)
    pairs : ndarray of bool, shape (S, n), optional
        The (set, track) pairs to measure (default: all); the others do not fit.

    Returns
    -------
    fits : ndarray of bool, shape (S, n)

    Notes
    -----
    The keys are taken in windows of time, and a pair off at one window is not measured in the next:
    most pairs fail early, so the cost is about that of the pairs that fit. A window's values are
    computed in blocks of at most :data:`_SET_BLOCK`.
    """
    S, K = sets.shape
    n = ref.shape[1]
    fits = np.ones((S, n), bool) if pairs is None else pairs.copy()
    a_all, b_all = _kept_at_or_before(sets.T).T, _kept_at_or_after(sets.T).T  # (S, K): held key at or before, after
    limit = budget * (1 + 1e-9)
    for w0 in range(0, K, _SET_WINDOW):
        s_of, k_of = np.nonzero(~sets[:, w0:w0 + _SET_WINDOW])  # the left-out keys of the window
        k_of += w0
        live = fits[s_of].any(axis=1)
        s_of, k_of = s_of[live], k_of[live]
        step = max(1, _SET_BLOCK // max(1, n))
        for lo in range(0, s_of.size, step):
            s, k = s_of[lo:lo + step], k_of[lo:lo + step]
            p, t = np.nonzero(fits[s])  # (left-out key, track) pairs still fitting
            if not p.size:
                continue
            s, k = s[p], k[p]
            a, b = a_all[s, k], b_all[s, k]
            span = frames[b] - frames[a]
            u = np.clip((frames[k] - frames[a]) / np.where(span > 0, span, 1.0), 0.0, 1.0)
            va, vb = stored[a, t], stored[b, t]  # (P, C)
            got = rot.slerp(va, vb, u) if rotation else va + (vb - va) * u[:, None]
            off = ~(_error(ref[k, t], got, rotation) <= limit[t])  # a NaN is off too
            fits[s[off], t[off]] = False
    return fits


def surely_off(over: NDArray[np.bool_], sets: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """Which tracks surely do not fit which key sets, shape (T, S), from their one-key costs alone.

    A set that leaves out a key while holding both its neighbours plays that key as their
    interpolation, which is the key's first-round thinning cost (:func:`_first_costs`): a track for
    which that is over budget (``over`` (T, K)) does not fit the set (``sets`` (S, K)). Exact: a
    track marked here is off on the set, whatever the rest of it.
    """
    gap = ~sets
    gap[:, 1:-1] &= sets[:, :-2] & sets[:, 2:]  # left out, both neighbours held
    gap[:, [0, -1]] = False
    return np.asarray(over.astype(np.float32) @ gap.astype(np.float32).T > 0)


def choose_key_sets(candidates: NDArray[np.bool_], fits: NDArray[np.bool_], elem: NDArray[np.float64],
                    start: NDArray[np.int64]) -> NDArray[np.int64]:
    """Which candidate key set each track uses, so the animation's bytes are fewest.

    Parameters
    ----------
    candidates : ndarray of bool, shape (C, K)
        Key sets; the last one is every key.
    fits : ndarray of bool, shape (T, C)
        Whether track t stays within its budget on set c (every track fits the last).
    elem : ndarray, shape (T,)
        Bytes a key of track t's output costs.
    start : ndarray of int, shape (T,)
        A first choice (the greedy sharing's), each track on a set it fits.

    Returns
    -------
    choice : ndarray of int, shape (T,)
        Each track's set, one it fits; in bytes never more than ``start``.

    Notes
    -----
    A facility-location problem: a set in use costs its time accessor (JSON and 4 bytes a key), a
    track ``elem`` bytes per key of its set. Local search from ``start``, each track on its cheapest
    set in use: open the set that saves most, or close the one whose tracks move most cheaply, until
    neither saves a byte.
    """
    if not fits[np.arange(len(start)), start].all():
        raise ValueError("choose_key_sets: a track starts on a key set it does not fit")
    n = candidates.sum(axis=1).astype(np.float64)
    opening = _TIME_ACCESSOR_JSON + 4.0 * n
    cost = np.where(fits, n[None, :] * elem[:, None], np.inf)  # (T, C)
    is_open = np.zeros(len(n), bool)
    is_open[start] = True
    for _ in range(4 * len(n)):
        open_cost = np.where(is_open[None, :], cost, np.inf)
        best = open_cost.min(axis=1)
        # Opening c: each track moves to c if cheaper.
        gain_open = opening + np.minimum(0.0, cost - best[:, None]).sum(axis=0)
        gain_open[is_open] = np.inf
        # Closing o: its tracks move to their next cheapest open set.
        at = np.argmin(open_cost, axis=1)
        second = np.sort(open_cost, axis=1)[:, 1] if open_cost.shape[1] > 1 else np.full(len(best), np.inf)
        moved = np.zeros(len(n))
        np.add.at(moved, at, second - best)
        gain_close = moved - opening
        gain_close[~is_open] = np.inf
        o, c = int(np.argmin(gain_open)), int(np.argmin(gain_close))
        if min(gain_open[o], gain_close[c]) >= 0:
            break
        if gain_open[o] <= gain_close[c]:
            is_open[o] = True
        else:
            is_open[c] = False
    return np.argmin(np.where(is_open[None, :], cost, np.inf), axis=1)


class Levers(NamedTuple):
    """What turns a tolerance into per-track budgets: body height (metres) and each joint's levers, shape (J,):
    the farthest descendant (``lever``) and the mean distance to its descendants (``arm``), both at least
    5% of body height."""

    height: float
    lever: NDArray[np.float64]
    arm: NDArray[np.float64]

    def budgets(self, tolerance: float, mean: bool = False) -> dict[str, NDArray[np.float64]]:
        """:func:`track_budgets` at ``tolerance`` (a fraction of body height).

        ``mean``: a rotation or scale error held to the tolerance as its descendants' mean displacement
        (``arm``) rather than the farthest one's (``lever``), as a translation error is (it moves every
        descendant by its length): for budgets spent against the playback's mean error.
        """
        tol = tolerance * self.height
        lever = self.arm if mean else self.lever
        return {"rotation": tol / (2 * lever), "translation": np.full(lever.size, tol), "scale": tol / lever}


def track_levers(kclip: KeyframedClip, scale: float, rest_pos: NDArray[np.float64] | None = None) -> Levers:
    """The body height and levers :func:`track_budgets` charges: computed once for any number of tolerances."""
    height = kinematics.body_height(Clip(kclip.skeleton, kclip.fps, kclip.rotations[:1],
                                         kclip.translations[:1])) * scale
    farthest, mean = arms(kclip, scale, rest_pos)
    least = _MIN_REACH * height
    return Levers(height, np.maximum(farthest, least), np.maximum(mean, least))


def track_budgets(kclip: KeyframedClip, scale: float, tolerance: float,
                  rest_pos: NDArray[np.float64] | None = None) -> dict[str, NDArray[np.float64]]:
    """Per path, each joint's largest track error, shape (J,), in the unit of :func:`_error`.

    A rotation error theta of joint j moves its descendants by at most ``2 reach_j sin(theta / 2)``
    (``reach_j``: farthest descendant in the rest pose, at least 5% of body height); a translation
    error by its length; a scale error ``ds`` by ``|ds| reach_j``: each budget is the error that
    moves a point ``tolerance`` x body height.
    """
    return track_levers(kclip, scale, rest_pos).budgets(tolerance)


def held_tracks(values: dict[str, NDArray[np.float64]], held: dict[str, NDArray[np.float64]],
                budgets: dict[str, NDArray[np.float64]], joints: dict[str, list[int]]) -> dict[str, list[int]]:
    """Per path, the joints of ``joints`` whose track needs a channel: the others stay within their
    budget of the value the node shows without one (``held``, shape (J, C), in the clip's joint space)
    at every key (``values``, shape (K, J, C)).

    gltfpack drops tracks the same way (a constant track equal to the node's own transform); a
    channel costs about 170 bytes of JSON (channel, sampler, output accessor) before its data,
    which on a 57-joint figure whose fingers barely move is a tenth of a 4% file.
    """
    out: dict[str, list[int]] = {}
    for path, js in joints.items():
        if not js:
            out[path] = []
            continue
        idx = np.asarray(js)
        err = _error(values[path][:, idx], held[path][idx][None], path == "rotation").max(axis=0)
        out[path] = [j for j, e in zip(js, err, strict=True) if not e <= budgets[path][j]]
    return out


def channel_keys(kclip: KeyframedClip, budgets: dict[str, NDArray[np.float64]], values: dict[str, NDArray[np.float64]],
                 stored: dict[str, NDArray[np.float64]], joints: dict[str, list[int]],
                 elem_bytes: dict[str, int]) -> dict[str, NDArray[np.bool_]]:
    """Per path, which keys each joint's track keeps (K, J) within its ``budgets`` (path -> (J,), from
    :func:`track_budgets`), and which tracks share a key set, for the fewest bytes.

    Each track is thinned on its own (:func:`thin`); greedy sharing (:func:`_share_key_sets`) proposes
    sets, :func:`choose_key_sets` picks among them for all tracks at once, and each chosen set is
    thinned for the tracks that share it (:func:`thin_together`). Every pose key stays in some track
    (so the keys read back are the pose keys).
    """
    K, J = kclip.num_keys, kclip.num_joints
    frames = kclip.keys.astype(np.float64)
    out: dict[str, NDArray[np.bool_]] = {}
    # Each track's one-key costs: thinning's first round, and the screen of the set choice below.
    alone = {p: _first_costs(frames, values[p], stored[p], p == "rotation") for p in values}
    for path, ref in values.items():
        only = np.zeros(J, bool)
        only[joints[path]] = True
        out[path] = thin(frames, ref, stored[path], np.where(only, budgets[path], 0.0), path == "rotation",
                         first=alone[path])
    tracks = [(p, j) for p in out for j in joints[p]]  # path by path: joints[p] are consecutive rows
    if not tracks:
        return out
    own = np.array([out[p][:, j] for p, j in tracks])  # (T, K)
    # Greedy sharing merges two sets at a time and never undoes a merge: once a track that needs every
    # key has a set, every track a byte cheaper there joins it. Its merges, each track's own set and
    # every key are the candidates a set-choice over all tracks at once picks from.
    seen: list[NDArray[np.bool_]] = []
    _share_key_sets(out, joints, elem_bytes, seen)
    shared = np.array([out[p][:, j] for p, j in tracks])
    candidates, where = np.unique(np.concatenate([own, shared, *(m[None] for m in seen), np.ones((1, K), bool)]),
                                  axis=0, return_inverse=True)
    own_idx, start = where.reshape(-1)[:len(tracks)], where.reshape(-1)[len(tracks):2 * len(tracks)]
    # Pairs that surely do not fit need not be measured: most of them (the choice's cost grows with
    # keys x tracks x sets).
    over = np.array([alone[p][:, j] > budgets[p][j] * (1 + 1e-9) for p, j in tracks])  # (T, K)
    screened = ~surely_off(over, candidates)
    fits = np.zeros((len(tracks), len(candidates)), bool)
    row = 0
    for path in out:
        idx = np.asarray(joints[path], np.int64)
        rows = slice(row, row + idx.size)
        row += idx.size
        if idx.size:
            fits[rows] = set_fits(frames, values[path][:, idx], stored[path][:, idx], candidates,
                                  path == "rotation", budgets[path][idx], pairs=screened[rows].T).T
    fits[:, -1] = True  # every key (np.unique sorts the all-true set last): the values themselves
    # A union can be further off than either set (interpolation across a key a track did not need): a
    # track the greedy sharing left on a set it does not fit starts on every key.
    start = np.where(fits[np.arange(len(tracks)), start], start, len(candidates) - 1)
    elem = np.array([elem_bytes[p] for p, _ in tracks], np.float64)
    choice = choose_key_sets(candidates, fits, elem, start)
    # Each chosen set was made for other tracks than those that chose it: thinned for them (each within its
    # budget, as it fits the set), it may lose keys, unless it is one of its members' own set (thinning
    # left no key that member could lose). A key no other set holds stays, so every pose key stays in
    # some track (the keys read back are the pose keys); the sets whose keys cost most go first.
    sets, group = np.unique(choice, return_inverse=True)
    masks = candidates[sets].copy()
    set_bytes = np.bincount(group, weights=elem, minlength=len(sets))  # a key's output bytes in each set
    for g in np.argsort(-set_bytes, kind="stable"):
        if np.any(own_idx[group == g] == sets[g]):
            continue
        held = np.asarray(np.delete(masks, g, axis=0).any(axis=0))
        members = [t for t, x in zip(tracks, group, strict=True) if x == g]
        masks[g] = thin_together(frames, values, stored, budgets, members, masks[g], pinned=~held)
    final = masks[group]  # (T, K)
    missing = np.asarray(~final.any(axis=0))
    if missing.any():

        def within(rows: NDArray[np.int64], new: NDArray[np.bool_]) -> bool:
            """Whether tracks ``rows`` on their ``new`` sets (R, K) are no further off than their budgets
            allow, or than they were (added keys change a track's spans)."""
            for path in out:
                on = rows[[tracks[r][0] == path for r in rows]]
                if on.size:
                    idx = np.array([tracks[r][1] for r in on])
                    v, st, rotation = values[path][:, idx], stored[path][:, idx], path == "rotation"
                    before = _track_error(frames, v, st, final[on].T, rotation)
                    after = _track_error(frames, v, st, new[np.searchsorted(rows, on)].T, rotation)
                    if np.any(after > np.maximum(budgets[path][idx] * (1 + 1e-9), before)):
                        return False
            return True

        final = _hold_pose_keys(final, group, missing, elem, within)
    for (p, j), row in zip(tracks, final, strict=True):
        out[p][:, j] = row
    return out


def _hold_pose_keys(final: NDArray[np.bool_], group: NDArray[np.int64], missing: NDArray[np.bool_],
                    elem: NDArray[np.float64],
                    within: Callable[[NDArray[np.int64], NDArray[np.bool_]], bool]) -> NDArray[np.bool_]:
    """Each track's key set with the pose keys no track holds added where they cost fewest bytes.

    Parameters
    ----------
    final : ndarray of bool, shape (T, K)
        Each track's key set.
    group : ndarray of int, shape (T,)
        Which shared set each track is on.
    missing : ndarray of bool, shape (K,)
        The pose keys no track holds.
    elem : ndarray, shape (T,)
        Bytes a key of each track's output costs.
    within : callable
        ``within(rows, sets)``: whether tracks ``rows`` (R,), increasing, stay within their budgets on
        ``sets`` (R, K).

    Returns
    -------
    final : ndarray of bool, shape (T, K)
        A copy, the keys added to every track of one set (each costs the set's tracks' ``elem`` and 4
        bytes of time) or to one track alone (which then needs a time accessor of its own unless its new
        set is one in use; the accessor a track frees by leaving a set it had alone is not counted):
        the cheapest choice that keeps its tracks within budget; failing all, every key for one track.
    """
    m = int(missing.sum())
    G = int(group.max()) + 1
    set_bytes = np.bincount(group, weights=elem, minlength=G)
    in_use = {row.tobytes() for row in final}
    options: list[tuple[float, NDArray[np.int64]]] = [(m * (set_bytes[g] + 4.0), np.flatnonzero(group == g))
                                                     for g in range(G)]
    for t in range(len(final)):
        grown = final[t] | missing
        accessor = 0.0 if grown.tobytes() in in_use else _TIME_ACCESSOR_JSON + 4.0 * grown.sum()
        options.append((elem[t] * m + accessor, np.array([t])))
    for _, rows in sorted(options, key=lambda o: o[0]):
        new = final[rows] | missing
        if within(rows, new):
            out = final.copy()
            out[rows] = new
            return out
    out = final.copy()
    out[int(np.argmin(elem))] = True  # every key plays the stored values themselves
    return out


def _prepare(kclip: KeyframedClip) -> KeyframedClip:
    """Check the interpolation; a one-key cubic clip becomes LINEAR (CUBICSPLINE needs two keys)."""
    if kclip.interpolation not in ("linear", "cubic"):
        raise UnsupportedFeatureError(
            f"the glTF writer writes LINEAR or CUBICSPLINE keys; got {kclip.interpolation!r} interpolation")
    if kclip.interpolation == "cubic" and kclip.num_keys < 2:
        return kclip.sample().keyframed([0])
    return kclip


def check_takes(takes: list[KeyframedClip]) -> None:
    """Every take animates the first one's skeleton (the one skin they share)."""
    sk = takes[0].skeleton
    for i, other in enumerate(takes[1:], 1):
        o = other.skeleton
        if o.names != sk.names or not np.array_equal(o.parents, sk.parents):
            raise MocapError(f"cannot write glTF: animation {i} ({_take_name(other, i)!r}) has another skeleton "
                             "than the first; the animations of one file share one skin")


def _take_name(kclip: KeyframedClip, index: int) -> str:
    """The glTF animation name of a take: its ``metadata["animation"]``, else the source file's stem."""
    name = kclip.metadata.get("animation")
    if isinstance(name, str) and name:
        return name
    stem = Path(str(kclip.metadata.get("source", "clip"))).stem or "clip"
    return stem if index == 0 else f"{stem} {index}"


#: A joint's static transform folded into its clip-local one (rotation (J, 4), translation (J, 3), uniform
#: scale (J,)): clip local = prefix * node local. The glTF reader folds non-joint ancestors in this way.
Prefix = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]


def to_node(prefix: Prefix | None, path: str, v: NDArray[np.float64], tangent: bool = False) -> NDArray[np.float64]:
    """Clip-local values ``(..., J, C)`` of ``path`` as the node's own (``prefix``'s inverse applied)."""
    if prefix is None:
        return v
    rp, tp, sp = prefix
    if path == "rotation":
        return rot.multiply(rot.conjugate(rp), v)
    if path == "translation":
        return rot.rotate(rot.conjugate(rp), v if tangent else v - tp) / sp[:, None]
    return v / sp[:, None]


def from_node(prefix: Prefix | None, path: str, v: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`to_node`'s inverse for values (not tangents)."""
    if prefix is None:
        return v
    rp, tp, sp = prefix
    if path == "rotation":
        return rot.multiply(rp, v)
    if path == "translation":
        return tp + rot.rotate(rp, v) * sp[:, None]
    return v * sp[:, None]


#: Largest difference (float32 values) between a constant track and its node's own value for which the
#: track gets no channel: the node shows its value when the animation does not target it.
_STATIC_TOL = 1e-6


def add_animation(blob: _Blob, kclip: KeyframedClip, scale: float, *, name: str | None, quantize: bool,
                  channel_tolerance: float, dry: bool, static: dict[str, NDArray[np.float64]],
                  nodes: list[int] | None = None, prefix: Prefix | None = None,
                  force: dict[str, set[int]] | None = None, lead: int = 0,
                  need_channel: bool = True, rest_pos: NDArray[np.float64] | None = None) -> tuple[Any, dict[str, Any]]:
    """One glTF animation of ``kclip`` appended to ``blob``'s document.

    Parameters
    ----------
    static : dict of path -> ndarray, shape (J, C)
        Each joint node's own translation/rotation/scale: a track that is constant at that value
        gets no channel (the node shows it anyway).
    nodes : list of int, optional
        The node of each joint (default: node ``j`` for joint ``j``).
    prefix : Prefix, optional
        Static transforms folded into the clip's joint-local values (see :func:`to_node`); the
        channels hold the nodes' own values.
    force : dict of path -> set of joint indices, optional
        Tracks that get a channel even when constant (the source animation targeted them).
    lead : int
        Frame of the source animation's first key: before it the reader held the first value, so
        a track's frame-0 key that repeats its next key (at or before ``lead``) is dropped, as
        the source has none (glTF holds the first key's value before it).
    need_channel : bool
        When nothing moves, still write the (constant) root rotation, so the animation has a
        channel and its duration; false when the caller adds other channels.
    rest_pos : ndarray, shape (J, 3), optional
        The rest pose's world positions in metres (:class:`Rig`), for the budgets' lever arms.

    Returns
    -------
    anim : _document.Animation
        Not yet appended to the document.
    info : dict
        The channel counts and ``channel_keys`` (keys over all tracks).
    """
    lib = blob.lib
    kclip = _prepare(kclip)
    cubic = kclip.interpolation == "cubic"
    sk = kclip.skeleton
    J = sk.num_joints
    force = force or {}
    key_times(kclip)  # refused unless the reader maps every key back to its frame
    rq = kclip.rotations / np.linalg.norm(kclip.rotations, axis=-1, keepdims=True)
    tr = kclip.translations * scale
    sc = kclip.scales
    if sc is None and (prefix is not None and np.any(prefix[2] != 1.0) or force.get("scale")):
        sc = np.ones_like(tr)  # the nodes' own scale is the prefix's inverse, or a targeted unit scale
    rq_n = rot.normalize(to_node(prefix, "rotation", rq))
    rq32 = rq_n.astype(np.float32)
    tr32 = to_node(prefix, "translation", tr).astype(np.float32)
    sc32 = None if sc is None else to_node(prefix, "scale", sc).astype(np.float32)
    rt32 = tt32 = st32 = None
    _check_float32(kclip, {"rotations": rq32, "translations": tr32, "scales": sc32})
    if cubic:
        # KeyframedClip gives a cubic clip every tangent (the scale ones exactly when it has scales).
        r_tan, t_tan, s_tan = kclip.rotation_tangents, kclip.translation_tangents, kclip.scale_tangents
        assert r_tan is not None and t_tan is not None
        # Same scaling as the values: unit for rotations (keys are unit), metres for translations.
        norm = np.linalg.norm(kclip.rotations, axis=-1, keepdims=True)
        rt32 = to_node(prefix, "rotation", r_tan / norm, tangent=True).astype(np.float32)
        tt32 = to_node(prefix, "translation", t_tan * scale, tangent=True).astype(np.float32)
        if sc32 is not None:
            s_t = np.zeros((2, *sc32.shape)) if s_tan is None else s_tan
            st32 = to_node(prefix, "scale", s_t, tangent=True).astype(np.float32)
        _check_float32(kclip, {"rotation tangents": rt32, "translation tangents": tt32, "scale tangents": st32},
                       tangents=True)

    def animated(path: str, values: NDArray[np.float32], tangents: NDArray[np.float32] | None) -> list[int]:
        moving = _varies(values) | np.any(np.abs(values[0] - static[path]) > _STATIC_TOL, axis=-1)
        if tangents is not None:
            moving |= np.any(tangents != 0, axis=(0, 1, 3))
        moving[sorted(force.get(path, ()))] = True
        return [int(j) for j in np.nonzero(moving)[0]]

    joints = {"rotation": animated("rotation", rq32, rt32), "translation": animated("translation", tr32, tt32)}
    if sc32 is not None:
        joints["scale"] = animated("scale", sc32, st32)
    if need_channel and not any(joints.values()):
        # an animation needs a channel: the (constant) root rotation keeps the duration
        joints["rotation"] = [int(np.nonzero(sk.parents < 0)[0][0])]
    node_of = list(range(J)) if nodes is None else nodes
    if dry:
        return _dry_animation(blob, kclip, name, joints, quantize, node_of)

    # Stored values: quantized rotations for LINEAR (CUBICSPLINE tangents are not unit quaternions: float).
    # Errors are measured in the clip's joint space: the stored node values mapped back through the prefix.
    quant = quantize and not cubic
    bits = np.full(J, MESHOPT_ROTATION_BITS)
    shorts = quantize_rotations(rq_n) if quant and not blob.meshopt else None
    if quant and blob.meshopt:
        rot_stored = _Blob.quaternion_filter_decoded(rq_n, MESHOPT_ROTATION_BITS)
    else:
        rot_stored = dequantize(shorts) if shorts is not None else rq32.astype(np.float64)
    values = {"rotation": rq, "translation": tr if prefix is not None else tr32.astype(np.float64)}
    stored = {"rotation": from_node(prefix, "rotation", rot_stored),
              "translation": from_node(prefix, "translation", tr32.astype(np.float64))}
    if sc32 is not None:
        assert sc is not None
        values["scale"] = sc if prefix is not None else sc32.astype(np.float64)
        stored["scale"] = from_node(prefix, "scale", sc32.astype(np.float64))
    kept: dict[str, NDArray[np.bool_] | None] = dict.fromkeys(values)
    # meshopt: per path, the EXPONENTIAL filter's rows of each track it holds within budget, and what
    # players decode (:func:`meshopt_vector_bits`); the other tracks stay float32
    exp_rows: dict[str, dict[int, NDArray[np.uint32]]] = {}
    vec_out: dict[str, NDArray[np.float32] | None] = {"translation": tr32, "scale": sc32}
    if not cubic and channel_tolerance > 0:
        held = {p: from_node(prefix, p, static[p]) for p in values}
        levers = track_levers(kclip, scale, rest_pos)
        budgets = levers.budgets(channel_tolerance)

        def widened(share: float, mean: bool = False) -> dict[str, NDArray[np.float64]]:
            """The budgets from :func:`error_tolerance` at ``share`` (``budgets`` when that is the floor)."""
            tol = error_tolerance(kclip, channel_tolerance, share)
            return budgets if tol == channel_tolerance else levers.budgets(tol, mean)

        # A track held at the node's value is off at every frame: it keeps the floor.
        needed = held_tracks(values, held, budgets, joints)
        for path in joints:
            forced = set(force.get(path, ()))
            joints[path] = [j for j in joints[path] if j in forced or j in needed[path]]
        if need_channel and not any(joints.values()):
            joints["rotation"] = [int(np.nonzero(sk.parents < 0)[0][0])]
        if quant and blob.meshopt:
            # The filters' rounding is spent from a budget like a dropped key's, but it is off at every key,
            # where a dropped key is off only between its neighbours: a smaller share of the playback's error.
            rb = widened(MESHOPT_ERROR_SHARE)
            # (``stored`` is read only by the per-channel keys, which meshopt files do without)
            bits, rot_stored = meshopt_rotation_bits(rq, rq_n, rb["rotation"], joints["rotation"], prefix,
                                                     rot_stored)
            for path, node_vals in (("translation", tr32), ("scale", sc32)):
                if node_vals is not None and joints[path]:
                    exp_rows[path], vec_out[path] = meshopt_vector_bits(path, values[path], node_vals,
                                                                        rb[path], joints[path], prefix)
        if not blob.meshopt:
            # Under meshopt a key dropped from a track saves little (the codec stores deltas), while each
            # key set of its own costs a time accessor: every track on the pose keys came out smaller
            # on all six clips tried (01_01: 25,952 against 26,012 bytes), and exact.
            elem = {"rotation": 8 if quant else 16, "translation": 12, "scale": 12}
            # A dropped key is spent against the playback's mean error: its subtree's mean displacement counts.
            kept.update(channel_keys(kclip, widened(THINNING_ERROR_SHARE, mean=True), values, stored, joints, elem))
    if lead > 0 and not cubic and kclip.num_keys > 2 and kclip.keys[1] <= lead:
        out_values: dict[str, NDArray[Any] | None] = {"rotation": rot_stored, **vec_out}
        for path in kept:
            mask = kept[path]
            mask = np.ones((kclip.num_keys, J), bool) if mask is None else mask
            nxt = np.argmax(mask[1:], axis=0) + 1  # each track's second kept key
            v = out_values[path]
            assert v is not None
            cols = np.arange(J)
            drop = (kclip.keys[nxt] <= lead) & np.all(v[0] == v[nxt, cols], axis=-1) & mask[1:].any(axis=0)
            mask[0, drop] = False
            kept[path] = mask
    frames = kclip.keys.astype(np.float64)
    time_acc: dict[bytes, int] = {}
    anim = lib.Animation(name=name)
    sign = _hemisphere_signs(rq_n, kept["rotation"])[..., None]
    rq_c = rq_n * sign
    # Rounding is symmetric (round half to even, the clip at +-1), so the shorts of -q are -(those of q).
    rot_out: NDArray[Any] = (shorts * sign.astype(np.int16) if shorts is not None
                             else rq_c.astype(np.float32))
    if quant and blob.meshopt:
        rot_out = np.empty(rq_c.shape, np.int16)
        for b in np.unique(bits):
            cols = np.nonzero(bits == b)[0]
            rot_out[:, cols] = _Blob.quaternion_filter(rq_c[:, cols], int(b)).reshape(rq_c[:, cols].shape)
    _add_channels(blob, anim, time_acc, "rotation", rot_out, joints["rotation"], kept["rotation"],
                  _SHORT if quant else _FLOAT, frames, kclip.fps, rt32, 0, node_of)
    for path, values32, tangents32 in (("translation", tr32, tt32), ("scale", sc32, st32)):
        if values32 is None:
            continue
        filtered = exp_rows.get(path, {})
        plain = [j for j in joints[path] if j not in filtered]
        _add_channels(blob, anim, time_acc, path, values32, plain, kept[path], _FLOAT, frames, kclip.fps,
                      tangents32, 0, node_of)
        if filtered:
            rows = values32.view(np.uint32).copy()  # the filter's words, bit for bit (some are NaNs as floats)
            for j, r in filtered.items():
                rows[:, j] = r
            _add_channels(blob, anim, time_acc, path, rows, sorted(filtered), kept[path], _FLOAT, frames,
                          kclip.fps, None, 0, node_of, kind=f"{path}_exp")
    track_keys = sum(int(k[:, joints[p]].sum()) if k is not None else len(joints[p]) * kclip.num_keys
                     for p, k in kept.items())
    info = _channel_info(joints, track_keys)
    if quant and blob.meshopt:
        used = bits[joints["rotation"]]  # (fewest, most) over the animated tracks
        info["rotation_bits"] = (int(used.min()), int(used.max())) if len(used) else (16, 16)
    return anim, info


def _channel_info(joints: dict[str, list[int]], track_keys: int) -> dict[str, Any]:
    """:func:`add_animation`'s ``info``: the channel counts and the keys over all tracks."""
    return {
        "rotation_channels": len(joints["rotation"]),
        "translation_channels": len(joints["translation"]),
        "scale_channels": len(joints.get("scale", [])),
        "channel_keys": track_keys,
    }


def _dry_animation(blob: _Blob, kclip: KeyframedClip, name: str | None, joints: dict[str, list[int]],
                   quantize: bool, nodes: list[int]) -> tuple[Any, dict[str, Any]]:
    """:func:`add_animation` of the every-frame estimate (``dry``): the LINEAR reconstruction of the
    same tracks, quantized as asked, every frame a key in every track; sizes only, so no values."""
    anim = blob.lib.Animation(name=name)
    time_acc: dict[bytes, int] = {}
    frames = kclip.keys.astype(np.float64)
    F = kclip.num_frames
    # _add_channels reads only each kind's component count and size when dry
    vec3 = (np.empty((0, 0, 3), np.float32), _FLOAT)
    kinds = {"rotation": (np.empty((0, 0, 4), np.int16 if quantize else np.float32), _SHORT if quantize else _FLOAT),
             "translation": vec3, "scale": vec3}
    for path, js in joints.items():
        like, ctype = kinds[path]
        _add_channels(blob, anim, time_acc, path, like, js, None, ctype, frames, kclip.fps, None, F, nodes)
    return anim, _channel_info(joints, sum(len(js) for js in joints.values()) * kclip.num_keys)


class Rig(NamedTuple):
    """What a file's skeleton fixes whatever its animation, computed once per write (the every-frame
    estimate and the file itself share it): the unit, the bind pose and the figure."""

    scale: float  # metres per scene unit
    how: str  # how the unit was found (:func:`._units.resolve_unit_scale`)
    rmat: NDArray[np.float64]  # (J, 3, 3) bind-pose world rotations
    pos: NDArray[np.float64]  # (J, 3) bind-pose world positions, metres
    figure: Any  # the figure mesh (:func:`_figure`), None without a mesh


def rig(kclip: KeyframedClip, unit_scale: float | None, mesh: bool) -> Rig:
    """:class:`Rig` of ``kclip`` (its skeleton and first pose) with ``unit_scale`` resolved."""
    scale, how = resolve_unit_scale(kclip, unit_scale)
    rmat, pos = _rest_world(kclip, scale)
    return Rig(scale, how, rmat, pos, _figure(kclip, pos) if mesh else None)


def build(kclip: KeyframedClip, *, unit_scale: float | None = None, mesh: bool = True, quantize: bool = True,
          channel_tolerance: float = CHANNEL_TOLERANCE, meshopt: bool = False,
          mesh_quantization: bool = False, dry: bool = False,
          extra: dict[str, Any] | None = None, others: tuple[KeyframedClip, ...] = (),
          fixed: Rig | None = None) -> tuple[Any, bytes, dict[str, Any]]:
    """The glTF document and its binary buffer for ``kclip`` (and ``others``, one animation each).

    Parameters
    ----------
    quantize : bool
        LINEAR rotations as normalized shorts (8 bytes a key) instead of float32.
    channel_tolerance : float
        Per-channel key removal bound (fraction of body height, see :func:`channel_keys`); 0 keeps
        every pose key in every animated track.
    meshopt : bool
        Every buffer view compressed with ``EXT_meshopt_compression`` (a required extension).
    mesh_quantization : bool
        The figure's positions as unsigned shorts (``KHR_mesh_quantization``, a required
        extension; 16 instead of 20 bytes a vertex). Always with ``meshopt``, which a player
        must support anyway.
    dry : bool
        The same file with every frame a key in every animated track, sizes only (no data): the
        buffer is zeros. For the every-frame size estimate.
    others : tuple of KeyframedClip
        Further animations of the same skeleton; the figure's nodes hold ``kclip``'s first pose.
    fixed : Rig, optional
        :func:`rig` of ``kclip`` with the same ``unit_scale`` and ``mesh``, when the caller has it.

    Returns
    -------
    gltf : _document.GLTF2
        With one buffer whose ``uri`` is unset (the caller sets it or writes a GLB), plus the
        fallback buffer with ``meshopt``.
    blob : bytes
        The buffer, padded to 4 bytes.
    info : dict
        ``metres_per_unit``, ``unit_from``, the channel counts and ``channel_keys`` (keys over all
        tracks) of the first animation, and ``animations``: one such dict per animation.
    """
    if not (channel_tolerance >= 0 and np.isfinite(channel_tolerance)):
        raise OptionError(f"writer 'gltf': option channel_tolerance={channel_tolerance!r} must be a number >= 0")
    takes = [_prepare(k) for k in (kclip, *others)]
    check_takes(takes)
    kclip = takes[0]
    lib = _document
    sk = kclip.skeleton
    J = sk.num_joints
    fixed = rig(kclip, unit_scale, mesh) if fixed is None else fixed
    scale, how = fixed.scale, fixed.how
    for k in takes:
        _check_finite(k, scale)
        _check_tangents(k, scale)
    gltf = lib.GLTF2(asset=lib.Asset(version="2.0", generator=GENERATOR))
    blob = _Blob(gltf, meshopt=meshopt and not dry, dry=dry)

    rq32 = (kclip.rotations[0] / np.linalg.norm(kclip.rotations[0], axis=-1, keepdims=True)).astype(np.float32)
    if quantize and (dry or kclip.interpolation != "cubic"):  # the dry file is the LINEAR reconstruction
        rq32 = node_rotations(rq32)
    tr32 = (kclip.translations[0] * scale).astype(np.float32)
    sc32 = None if kclip.scales is None else kclip.scales[0].astype(np.float32)

    roots = [int(j) for j in np.nonzero(sk.parents < 0)[0]]
    for j in range(J):
        node = lib.Node(name=sk.names[j], children=sk.children(j) or [])
        # Defaults (zero translation, identity rotation, unit scale) are left out of the JSON.
        if np.any(tr32[j] != 0):
            node.translation = _short(tr32[j])
        if np.any(rq32[j] != np.float32(rot.IDENTITY)):
            node.rotation = _short(rq32[j])
        if sc32 is not None and np.any(sc32[j] != 1.0):
            node.scale = _short(sc32[j])
        gltf.nodes.append(node)
    scene_nodes = roots
    if len(roots) > 1:
        gltf.nodes.append(lib.Node(name="skeleton", children=roots))
        scene_nodes = [len(gltf.nodes) - 1]
    common_root = scene_nodes[0]

    rmat, pos, figure = fixed.rmat, fixed.pos, fixed.figure
    quantized = mesh and (meshopt or mesh_quantization)
    qpos, dequant = quantize_positions(figure.points) if figure is not None and quantized else (None, None)
    ibm = blob.accessor("ibm", _inverse_bind_matrices(rmat, pos, dequant), _FLOAT, J, "MAT4")
    gltf.skins.append(lib.Skin(name="skeleton", joints=list(range(J)), inverseBindMatrices=ibm, skeleton=common_root))
    if mesh:
        m = _add_mesh(blob, gltf, kclip, figure, qpos)
        gltf.nodes.append(lib.Node(name="figure", mesh=m, skin=0))
        scene_nodes = scene_nodes + [len(gltf.nodes) - 1]
    gltf.scenes.append(lib.Scene(nodes=scene_nodes))
    gltf.scene = 0

    # What a node shows where an animation does not target it: the first take's first pose.
    static = {"rotation": rq32.astype(np.float64), "translation": tr32.astype(np.float64),
              "scale": np.ones((J, 3)) if sc32 is None else sc32.astype(np.float64)}
    infos = []
    for i, take in enumerate(takes):
        name = _take_name(take, i) if len(takes) > 1 or "animation" in take.metadata else \
            (Path(str(take.metadata.get("source", "clip"))).stem or "clip")
        anim, a_info = add_animation(blob, take, scale, name=name, quantize=quantize,
                                     channel_tolerance=channel_tolerance, dry=dry, static=static, rest_pos=pos)
        gltf.animations.append(anim)
        infos.append({"name": name, **a_info})
    info: dict[str, Any] = {"metres_per_unit": scale, "unit_from": how,
                            **{k: v for k, v in infos[0].items() if k != "name"}, "animations": infos}
    gltf.asset.extras = _extras(kclip, scale, how, extra or {}, takes if len(takes) > 1 else None)
    data = blob.finish()
    gltf.buffers.append(lib.Buffer(byteLength=blob.length))
    required = [_MESH_QUANTIZATION] if quantized else []
    if blob.meshopt:
        gltf.buffers.append(lib.Buffer(byteLength=blob.fallback_length, extensions={_MESHOPT: {"fallback": True}}))
        required.append(_MESHOPT)
    if required:
        gltf.extensionsUsed = list(required)
        gltf.extensionsRequired = list(required)
    return gltf, data, info


def _glb(text: bytes, data: bytes) -> bytes:
    """A GLB container: the JSON chunk (padded with spaces) and the BIN chunk (already padded with zeros)."""
    text += b" " * (-len(text) % 4)
    total = 12 + 8 + len(text) + 8 + len(data)
    head = struct.pack("<4sII", b"glTF", 2, total) + struct.pack("<II", len(text), _CHUNK_JSON)
    return head + text + struct.pack("<II", len(data), _CHUNK_BIN) + data


def _bin_digest(data: bytes | None) -> dict[str, Any]:
    """``buffers[0].extras`` of a .gltf whose buffer is the side file ``data`` (None: embedded or GLB: nothing).

    The host renames the .bin into place first and the .gltf last; a kill between the two renames
    pairs a new .bin with the old .gltf (or the reverse for a kill during the rollback), which the
    reader detects by this SHA-256 (:data:`._container.BIN_DIGEST`).
    """
    return {} if data is None else {BIN_DIGEST: hashlib.sha256(data).hexdigest()}


def _serialise(gltf: Any, data: bytes, suffix: str, embed: bool, bin_name: str) -> tuple[bytes, bytes | None]:
    """Bytes of the main file and of the side ``.bin`` (None when there is none)."""
    if suffix == ".glb":
        gltf.buffers[0].uri = None
        gltf.buffers[0].extras = {}
        return _glb(gltf.gltf_to_json(separators=(",", ":"), indent=None).encode("utf-8"), data), None
    if embed:
        gltf.buffers[0].uri = "data:application/octet-stream;base64," + base64.b64encode(data).decode("ascii")
        side = None
    else:
        gltf.buffers[0].uri = quote(bin_name)  # a URI: spaces and the like percent-encoded
        side = data
    gltf.buffers[0].extras = _bin_digest(side)
    text = gltf.gltf_to_json(separators=(",", ":"), indent=None)
    return text.encode("utf-8"), side


def _serialise_doc(doc: dict[str, Any], data: bytes, suffix: str, embed: bool,
                   bin_name: str) -> tuple[bytes, bytes | None]:
    """:func:`_serialise` for a JSON document kept as dicts (a rewritten source asset)."""
    buf = doc["buffers"][0]
    buf.pop("uri", None)
    _set_bin_digest(buf, None)  # the source's own record (a file this writer wrote) names another .bin
    if suffix == ".glb":
        return _glb(json.dumps(doc, separators=(",", ":")).encode("utf-8"), data), None
    side = None
    if embed:
        buf["uri"] = "data:application/octet-stream;base64," + base64.b64encode(data).decode("ascii")
    else:
        buf["uri"], side = quote(bin_name), data
        _set_bin_digest(buf, side)
    doc["buffers"][0] = {"uri": buf.pop("uri"), **buf}
    return json.dumps(doc, separators=(",", ":")).encode("utf-8"), side


def _set_bin_digest(buf: dict[str, Any], side: bytes | None) -> None:
    """Put :func:`_bin_digest` of ``side`` into a buffer object's extras (or take an old one out).

    A source's other extras stay as they were (an empty object too); extras that are not an object
    (a string, say) are kept, and then no digest is recorded rather than the source's value lost.
    """
    extras = buf.get("extras")
    if extras is not None and not isinstance(extras, dict):
        return
    rest = {k: v for k, v in (extras or {}).items() if k != BIN_DIGEST}
    if side is not None:
        buf["extras"] = {**rest, **_bin_digest(side)}
    elif extras is not None and BIN_DIGEST in extras:
        if rest:
            buf["extras"] = rest
        else:
            del buf["extras"]


def _doc_size(doc: dict[str, Any], length: int, suffix: str, embed: bool, bin_name: str) -> int:
    """Bytes :func:`_serialise_doc` writes for ``doc`` with a buffer of ``length`` bytes, without the data."""
    doc = {**doc, "buffers": [dict(b) for b in doc["buffers"]]}
    doc["buffers"][0].pop("uri", None)
    _set_bin_digest(doc["buffers"][0], None)
    if suffix == ".glb":
        text = json.dumps(doc, separators=(",", ":")).encode("utf-8")
        return 28 + len(text) + (-len(text) % 4) + length
    doc["buffers"][0]["uri"] = ("data:application/octet-stream;base64," + "A" * (4 * ((length + 2) // 3))) \
        if embed else quote(bin_name)
    _set_bin_digest(doc["buffers"][0], None if embed else b"")  # a digest is as long whatever the data
    return len(json.dumps(doc, separators=(",", ":")).encode("utf-8")) + (0 if embed else length)


def _fixed_point(make: Any, dense_bytes: int) -> tuple[bytes, bytes | None, int]:
    """Serialise with ``asset.extras["mocapcompress:size"]`` recording the file's own size.

    The record changes the file's own size: iterate to the fixed point (a few bytes move). ``make(record)``
    puts the record in and returns ``(main, side)``; only the record changes between rounds.
    """
    size = 0
    main, side = make({"bytes": 0, "dense_bytes": dense_bytes, "ratio": None})
    for _ in range(_MAX_SIZE_ITERATIONS):
        ratio = round(dense_bytes / size, 3) if size else None
        main, side = make({"bytes": size, "dense_bytes": dense_bytes, "ratio": ratio})
        new = len(main) + (len(side) if side is not None else 0)
        if new == size:
            break
        size = new
    return main, side, size


def encode(
    kclip: KeyframedClip,
    suffix: str = ".glb",
    *,
    unit_scale: float | None = None,
    mesh: bool = True,
    embed: bool = False,
    size_ratio: bool = True,
    quantize: bool = True,
    channel_tolerance: float = CHANNEL_TOLERANCE,
    meshopt: bool = False,
    mesh_quantization: bool = False,
    bin_name: str = "clip.bin",
    others: tuple[KeyframedClip, ...] = (),
    out_path: Path | None = None,
) -> tuple[bytes, bytes | None, dict[str, Any]]:
    """Encode ``kclip`` (and ``others``, one glTF animation each) in memory.

    A clip read from a glTF file that is still there unchanged, with that file's skin, is
    written into that asset (only the animation data replaced, see :mod:`._asset`); otherwise a
    skinned figure is built for it. ``out_path`` (the final output) places relative image URIs
    of a rewritten asset.

    With ``size_ratio``, ``asset.extras["mocapcompress:size"]`` records the
    total bytes written (main file plus side buffer), the bytes the same writer
    writes for the reconstruction with every frame a key (see :func:`_dense_estimate`),
    and their ratio.

    Returns
    -------
    main : bytes
    side : bytes or None
        The ``.bin`` buffer of a non-embedded ``.gltf``.
    info : dict
        See :func:`build`; with ``bytes``, ``dense_bytes`` and ``size_ratio`` when measured, and
        ``asset`` (True when the source asset was rewritten).
    """
    takes = [kclip, *others]
    for k in takes:
        _check_finite(k)
        _check_tangents(k, 1.0)
        check_timeline(k)
    if not (channel_tolerance >= 0 and np.isfinite(channel_tolerance)):
        raise OptionError(f"writer 'gltf': option channel_tolerance={channel_tolerance!r} must be a number >= 0")
    from ._asset import _Refused, find_source

    source = find_source(takes, unit_scale)
    if source is not None:
        try:
            return _encode_asset(source, takes, suffix, embed=embed, size_ratio=size_ratio, quantize=quantize,
                                 channel_tolerance=channel_tolerance, meshopt=meshopt, bin_name=bin_name,
                                 out_path=out_path or source.asset.path)
        except _Refused as exc:
            warnings.warn(f"glTF writer: {exc}; writing a new skinned figure with the animation instead of the "
                          "source asset", UserWarning, stacklevel=3)
    fixed = rig(_prepare(kclip), unit_scale, mesh)  # the unit, bind pose and figure: once for both files
    build_clip = functools.partial(build, kclip, unit_scale=unit_scale, mesh=mesh, quantize=quantize,
                                   channel_tolerance=channel_tolerance, meshopt=meshopt,
                                   mesh_quantization=mesh_quantization, others=others, fixed=fixed)
    if size_ratio:
        dense_bytes = _dense_estimate(kclip, unit_scale, mesh, quantize, suffix, embed, bin_name, others,
                                      mesh_quantization=mesh_quantization, fixed=fixed)
        # Only asset.extras changes between rounds, so the file is built once (key thinning is the costly part).
        g, d, info = build_clip(extra={"mocapcompress:size": {"bytes": 0, "dense_bytes": dense_bytes, "ratio": None}})
        # Serialised once; the rounds patch the parsed dict.
        main, side = _serialise(g, d, suffix, embed, bin_name)
        doc = json.loads(main[20:20 + int.from_bytes(main[12:16], "little")] if suffix == ".glb" else main)

        def make(record: dict[str, Any]) -> tuple[bytes, bytes | None]:
            doc["asset"]["extras"]["mocapcompress:size"] = record
            text = json.dumps(doc, separators=(",", ":")).encode("utf-8")
            return (_glb(text, d), None) if suffix == ".glb" else (text, side)

        main, side, size = _fixed_point(make, dense_bytes)
        info.update(bytes=size, dense_bytes=dense_bytes, size_ratio=dense_bytes / size, asset=False)
        return main, side, info
    g, d, info = build_clip()
    main, side = _serialise(g, d, suffix, embed, bin_name)
    info["bytes"] = len(main) + (len(side) if side is not None else 0)
    info["asset"] = False
    return main, side, info


def _encode_asset(source: Any, takes: list[KeyframedClip], suffix: str, *, embed: bool, size_ratio: bool,
                  quantize: bool, channel_tolerance: float, meshopt: bool, bin_name: str,
                  out_path: Path) -> tuple[bytes, bytes | None, dict[str, Any]]:
    """:func:`encode` into the source asset (:func:`._asset.build_asset`)."""
    from ._asset import build_asset

    build_doc = functools.partial(build_asset, source, takes, out_path, quantize=quantize)
    if not size_ratio:
        doc, data, _, info = build_doc(channel_tolerance=channel_tolerance, meshopt=meshopt)
        main, side = _serialise_doc(doc, data, suffix, embed, bin_name)
        info.update(bytes=len(main) + (len(side) if side is not None else 0), asset=True)
        return main, side, info
    placeholder = {"mocapcompress:size": {"bytes": 0, "dense_bytes": 0, "ratio": None}}
    # The every-frame file: the same asset, every frame a key in every animated track, no meshopt.
    dense_doc, _, dense_len, _ = build_doc(channel_tolerance=0.0, meshopt=False, dry=True, extra=placeholder)
    dense_bytes = _doc_size(dense_doc, dense_len, suffix, embed, bin_name)
    doc, data, _, info = build_doc(channel_tolerance=channel_tolerance, meshopt=meshopt, extra=placeholder)

    def make(record: dict[str, Any]) -> tuple[bytes, bytes | None]:
        doc["asset"]["extras"]["mocapcompress:size"] = record
        return _serialise_doc(doc, data, suffix, embed, bin_name)

    main, side, size = _fixed_point(make, dense_bytes)
    info.update(bytes=size, dense_bytes=dense_bytes, size_ratio=dense_bytes / size, asset=True)
    return main, side, info


def _dense_estimate(kclip: KeyframedClip, unit_scale: float | None, mesh: bool, quantize: bool, suffix: str,
                    embed: bool, bin_name: str, others: tuple[KeyframedClip, ...] = (), *,
                    mesh_quantization: bool = False, fixed: Rig | None = None) -> int:
    """Bytes this writer writes for ``kclip.sample()`` with every frame a key in every animated track.

    The same options but no per-channel key removal and no meshopt (whose size is only known by
    encoding). Laid out without data (:func:`build` ``dry``), so it costs no memory per frame (writing
    that file cost 3.8x the clip's arrays on a million frames): the dense file animates the same
    channels (a channel constant over the keys is constant in their reconstruction; tangents count
    as change), LINEAR, one time accessor of ``F`` entries. Only ``asset.extras`` differs (the
    record itself: tens of bytes).
    """
    g, _, _ = build(kclip, unit_scale=unit_scale, mesh=mesh, quantize=quantize, channel_tolerance=0.0, dry=True,
                    mesh_quantization=mesh_quantization,
                    extra={"mocapcompress:size": {"bytes": 0, "dense_bytes": 0, "ratio": None}}, others=others,
                    fixed=fixed)
    n = g.buffers[0].byteLength
    if suffix == ".glb":
        # header 12, two chunk headers 8 each, the JSON padded to 4, the buffer (already padded)
        text = g.gltf_to_json(separators=(",", ":"), indent=None).encode("utf-8")
        return 28 + len(text) + (-len(text) % 4) + n
    g.buffers[0].uri = ("data:application/octet-stream;base64," + "A" * (4 * ((n + 2) // 3))) if embed else \
        quote(bin_name)
    g.buffers[0].extras = _bin_digest(None if embed else b"")  # a digest is as long whatever the data
    text = g.gltf_to_json(separators=(",", ":"), indent=None).encode("utf-8")
    return len(text) + (0 if embed else n)


def write(path: str | os.PathLike[str], kclip: KeyframedClip, *, stage: Any, unit_scale: float | None = None,
          mesh: bool = True, embed: bool = False, size_ratio: bool = True, quantize: bool = True,
          channel_tolerance: float = CHANNEL_TOLERANCE, meshopt: bool = False, mesh_quantization: bool = False,
          others: tuple[KeyframedClip, ...] = ()) -> None:
    """Write ``kclip`` (and ``others``) as ``.glb`` (binary, one file) or ``.gltf`` (JSON, with ``NAME.bin``
    or embedded); into its source asset when it came from one (see :func:`encode`)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".glb", ".gltf"):
        suffix = ".glb"  # an explicit --to gltf with another extension: binary, the single-file form
    bin_path = path.with_suffix(".bin")
    try:
        main, side, _ = encode(kclip, suffix, unit_scale=unit_scale, mesh=mesh, embed=embed, size_ratio=size_ratio,
                               quantize=quantize, channel_tolerance=channel_tolerance, meshopt=meshopt,
                               mesh_quantization=mesh_quantization, bin_name=bin_path.name, others=others,
                               out_path=path)
    except FormatError as exc:
        if exc.path is not None:
            raise
        raise type(exc)(exc.message, path) from None  # one line naming the output
    except (OptionError, MissingDependencyError):
        raise
    except MocapError as exc:
        if str(exc).startswith(f"{path}:"):
            raise
        raise MocapError(f"{path}: {exc}") from None
    if side is not None:
        stage(bin_path).write_bytes(side)
        # The .gltf records the .bin's SHA-256: renamed first, a kill between the two renames leaves a
        # pair the reader refuses, also where the old .gltf was another program's, with no record.
        if hasattr(stage, "first"):
            stage.first(path)
    stage(path).write_bytes(main)


def summary(path: str | os.PathLike[str]) -> dict[str, Any]:
    """``asset.extras`` of a file this writer wrote (for tools and tests), read without pygltflib."""
    raw = Path(path).read_bytes()
    if raw[:4] == b"glTF":
        n = int.from_bytes(raw[12:16], "little")
        doc = json.loads(raw[20 : 20 + n])
    else:
        doc = json.loads(raw)
    return doc.get("asset", {}).get("extras", {})
