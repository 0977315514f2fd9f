"""Up axes: which way a clip's world is up, and turning a clip to another up axis.

A reader reports its source's up axis in ``metadata["up_axis"]`` (``"Y"`` or
``"Z"``) and where that came from in ``metadata["up_axis:source"]``
(``"file"`` when the format declares it, ``"format"`` when the format fixes it,
``"user"`` for a reader option, ``"guess"``). A clip without the entry is
Y-up. A writer whose format is up along one axis by definition (glTF: +Y)
declares it on its :class:`~mocapcompress.host.hookspecs.Writer`, and the host
turns the clip with :func:`reorient` before the writer sees it.

Turning is done on the root joints only: every root's rotation, translation
(and their tangents), rest rotation and rest offset are rotated by one
quaternion. The joints below keep their local values, so the motion means the
same; only the world it stands in turns.

Formats that store no up axis (BVH, ASF/AMC) guess it with
:func:`guess_clip_up_axis`: a standing figure is mirror-symmetric across a
vertical plane (left and right) and far from symmetric across a horizontal
one (head above, feet below), whichever way it faces. The rest pose is used,
turned the way the figure's root turns it in the clip, so arm and leg motion
does not blur the test and a rest pose that the root stands up (a Y-up rest
with a root rotation that stands it along Z) is judged as it is seen.
"""

from __future__ import annotations

import weakref
from dataclasses import replace
from typing import NamedTuple, TypeVar

import numpy as np
from numpy.typing import NDArray

from mocapcompress import kinematics
from mocapcompress import rotations as rot
from mocapcompress.model import Clip, KeyframedClip, Skeleton

__all__ = ["UP_AXES", "UP_AXIS_SOURCES", "up_axis_of", "parse_up_axis", "turn_between", "reorient",
           "reorient_skeleton", "reference_joints", "body_root", "sample_frames", "rest_positions",
           "Figure", "rest_figure", "sample_poses", "guess_up_axis", "guess_clip_up_axis"]

#: The up axes a clip may declare.
UP_AXES = ("Y", "Z")

#: Where ``metadata["up_axis"]`` came from, in ``metadata["up_axis:source"]``.
UP_AXIS_SOURCES = ("file", "format", "user", "guess")

#: Frames sampled (evenly over the clip) by the guesses: enough for a median, cheap for any length.
SAMPLE_FRAMES = 32

_HALF = np.sqrt(0.5)
#: The quaternion (xyzw) taking a world whose up is the first axis to one whose up is the second: a quarter
#: turn about X, the axis both conventions share. Z-up -> Y-up maps (x, y, z) to (x, z, -y), as Blender's and
#: Maya's glTF exporters do, so a figure facing -Y in a Z-up scene faces +Z in glTF.
_TURNS = {
    ("Z", "Y"): np.array([-_HALF, 0.0, 0.0, _HALF]),
    ("Y", "Z"): np.array([_HALF, 0.0, 0.0, _HALF]),
}

C = TypeVar("C", Clip, KeyframedClip)


def up_axis_of(clip: Clip | KeyframedClip) -> str:
    """The clip's up axis: ``metadata["up_axis"]`` upper-cased, ``"Y"`` when absent.

    Raises
    ------
    ValueError
        When the metadata names an axis other than Y or Z.
    """
    axis = str(clip.metadata.get("up_axis", "Y")).upper()
    if axis not in UP_AXES:
        raise ValueError(f"up axis {clip.metadata.get('up_axis')!r} is not one of {', '.join(UP_AXES)}")
    return axis


def turn_between(source: str, target: str) -> NDArray[np.float64] | None:
    """The quaternion (xyzw, shape (4,)) turning a ``source``-up world into a ``target``-up one; None if equal."""
    source, target = source.upper(), target.upper()
    for axis in (source, target):
        if axis not in UP_AXES:
            raise ValueError(f"up axis {axis!r} is not one of {', '.join(UP_AXES)}")
    return None if source == target else _TURNS[(source, target)].copy()


def reorient_skeleton(skeleton: Skeleton, turn: NDArray[np.float64]) -> Skeleton:
    """``skeleton`` with every root's rest offset and rest rotation turned by ``turn`` (xyzw, shape (4,))."""
    roots = skeleton.parents < 0
    offsets = np.array(skeleton.offsets)
    rest = np.array(skeleton.rest_rotations)
    offsets[roots] = rot.rotate(turn, offsets[roots])
    rest[roots] = rot.multiply(turn, rest[roots])
    return Skeleton(skeleton.names, skeleton.parents, offsets, rest, skeleton.is_end)


def reorient(clip: C, up_axis: str) -> C:
    """``clip`` standing in a ``up_axis``-up world (``metadata["up_axis"]`` updated); itself if already so.

    Parameters
    ----------
    clip : Clip or KeyframedClip
    up_axis : {"Y", "Z"}

    Returns
    -------
    Clip or KeyframedClip
        The same type. Roots' rotations ``(N, R, 4)`` become ``turn * q``,
        their translations ``(N, R, 3)`` ``turn (t)``; cubic tangents follow
        (both maps are linear), scales are local and unchanged.
    """
    turn = turn_between(up_axis_of(clip), up_axis)
    if turn is None:
        return clip
    roots = np.nonzero(clip.skeleton.parents < 0)[0]
    rotations = np.array(clip.rotations)
    translations = np.array(clip.translations)
    rotations[:, roots] = rot.multiply(turn, rotations[:, roots])
    translations[:, roots] = rot.rotate(turn, translations[:, roots])
    changes: dict[str, object] = {
        "skeleton": reorient_skeleton(clip.skeleton, turn),
        "rotations": rotations,
        "translations": translations,
        "metadata": {**clip.metadata, "up_axis": up_axis.upper()},
    }
    if isinstance(clip, KeyframedClip) and clip.interpolation == "cubic":
        assert clip.rotation_tangents is not None and clip.translation_tangents is not None
        rt = np.array(clip.rotation_tangents)
        tt = np.array(clip.translation_tangents)
        rt[:, :, roots] = rot.multiply(turn, rt[:, :, roots])
        tt[:, :, roots] = rot.rotate(turn, tt[:, :, roots])
        changes["rotation_tangents"], changes["translation_tangents"] = rt, tt
    return replace(clip, **changes)  # type: ignore[arg-type]


def parse_up_axis(value: object, what: str) -> str:
    """``"Y"`` or ``"Z"`` from a reader option's value (any case); ValueError naming ``what`` otherwise."""
    axis = str(value).strip().upper()
    if axis not in UP_AXES:
        raise ValueError(f"{what}={value!r} must be Y or Z")
    return axis


def reference_joints(skeleton: Skeleton) -> NDArray[np.bool_]:
    """Joints above the body: a root with exactly one child that carries the whole figure, shape (J,) bool.

    Exporters put a reference node on the floor above the hips (Blender's
    ``root``; Bandai files, whose root lies at the origin while the hips start
    metres away). Such a joint has one child, itself a branching joint, and
    carries no limb, so it is no part of the figure's extent. Walked down while
    it holds (a chain of reference nodes); skeletons of 6 joints or fewer (test
    chains) have none.
    """
    J = skeleton.num_joints
    ref = np.zeros(J, bool)
    if J <= 6:
        return ref
    parents = skeleton.parents
    children = [np.nonzero(parents == j)[0] for j in range(J)]
    for r in np.nonzero(parents < 0)[0]:
        j = int(r)
        while len(children[j]) == 1 and not skeleton.is_end[children[j][0]] and len(children[children[j][0]]) >= 2:
            ref[j] = True
            j = int(children[j][0])
    return ref


def body_root(skeleton: Skeleton) -> int:
    """The first root's body joint (the hips): the root itself unless it is a :func:`reference_joints` node."""
    ref = reference_joints(skeleton)
    j = int(np.nonzero(skeleton.parents < 0)[0][0])
    while ref[j]:
        j = int(np.nonzero(skeleton.parents == j)[0][0])
    return j


def sample_frames(num_frames: int, count: int = SAMPLE_FRAMES) -> NDArray[np.int64]:
    """Up to ``count`` frame indices spread evenly over ``num_frames`` (first and last included), shape (n,)."""
    n = max(1, min(int(num_frames), int(count)))
    return _distinct(np.linspace(0, max(num_frames - 1, 0), n).round().astype(np.int64))


def _distinct(idx: NDArray[np.int64]) -> NDArray[np.int64]:
    """Sorted ``idx`` (n,) without repeats: np.unique's result, without the numpy.ma import it costs (~20 ms)."""
    return idx[np.concatenate(([True], idx[1:] != idx[:-1]))]


#: World positions of each skeleton's rest pose, kept for as long as the skeleton lives (it is immutable).
_REST: weakref.WeakKeyDictionary[Skeleton, NDArray[np.float64]] = weakref.WeakKeyDictionary()
#: :func:`rest_figure` of each skeleton; the guesses of one read ask for it twice (up axis, then unit).
_FIGURES: weakref.WeakKeyDictionary[Skeleton, Figure | str] = weakref.WeakKeyDictionary()


def _read_only(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """``a`` itself, made read-only (it is shared from a cache)."""
    a.flags.writeable = False
    return a


def rest_positions(skeleton: Skeleton) -> NDArray[np.float64]:
    """World joint positions of the rest pose (rest rotations and offsets), shape (J, 3), read-only."""
    pos = _REST.get(skeleton)
    if pos is None:
        pos = _read_only(kinematics.pose_positions(skeleton, skeleton.rest_rotations[None],
                                                   skeleton.offsets[None])[0])
        _REST[skeleton] = pos
    return pos


def _directions(count: int = 256) -> NDArray[np.float64]:
    """Unit vectors spread evenly over a hemisphere (a Fibonacci lattice) plus the three axes, shape (count + 3, 3)."""
    i = np.arange(count) + 0.5
    z = i / count  # z in (0, 1): a normal and its opposite are the same mirror
    phi = np.pi * (1.0 + np.sqrt(5.0)) * i
    r = np.sqrt(1.0 - z * z)
    return np.vstack([np.eye(3), np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)])


_MIRRORS = _directions()
_AXIS = {"X": 0, "Y": 1, "Z": 2}


#: Largest ``m * n * k`` of a matrix product OpenBLAS (NumPy's wheels) computes on the calling
#: thread alone (its ``SMP_THRESHOLD_MIN * GEMM_MULTITHREAD_THRESHOLD``, 65536 * 4).
_SERIAL_BLAS = 1 << 18


def _mirror_misfit(points: NDArray[np.float64], normals: NDArray[np.float64]) -> NDArray[np.float64]:
    """Mean distance from each point mirrored across the plane through the origin with normal ``n`` to the
    nearest point of the set: 0 for a set symmetric across that plane.

    ``points (J, 3)``, ``normals (M, 3)`` unit vectors; returns ``(M,)``. Normals go in blocks so the
    ``(block, J, J)`` distance table stays small for skeletons of hundreds of joints.
    """
    out = np.empty(normals.shape[0])
    norms = np.einsum("kc,kc->k", points, points)
    pairs = norms[:, None] + norms[None, :]  # (J, J): |p_i|^2 + |p_k|^2, the same for every normal
    J = points.shape[0]
    block = max(1, 2_000_000 // max(1, J**2))
    # Rows of the (M * J, 3) @ (3, J) product per call: few enough for one BLAS thread (a threaded
    # OpenBLAS product leaves its worker spinning on the other core for ~80 ms: each read of the
    # benchmark skeleton took ~75 ms of CPU from other work). Any split of its rows gives the same values.
    rows = max(1, _SERIAL_BLAS // (3 * J))
    for lo in range(0, normals.shape[0], block):
        n = normals[lo : lo + block]
        mirrored = (points[None] - 2.0 * (points @ n.T).T[:, :, None] * n[:, None, :]).reshape(-1, 3)  # (M J, 3)
        # |m - p|^2 = |p|^2 + |p|^2 - 2 m.p (a mirror keeps lengths): no (M, J, J, 3) temporary;
        # in place, as the table's temporaries were fresh pages (2 x 2.7 MB at 259 normals, 36 joints).
        sq = np.empty((len(n), J, J))
        flat = sq.reshape(-1, J)
        for r in range(0, len(mirrored), rows):
            np.matmul(mirrored[r : r + rows], points.T, out=flat[r : r + rows])
        sq *= 2.0
        np.subtract(pairs, sq, out=sq)
        out[lo : lo + block] = np.sqrt(np.maximum(sq.min(axis=2), 0.0)).mean(axis=1)
    return out


class Figure(NamedTuple):
    """A skeleton's rest pose read as a standing figure (:func:`rest_figure`).

    ``tall (3,)`` is its vertical in rest coordinates (unit vector, sign
    arbitrary), ``lateral (3,)`` the normal of its mirror plane, ``height`` its
    rest extent along ``tall`` over the body joints (scene units), ``top`` and
    ``bottom`` the joints (indices into the skeleton) within 10% of its
    height of either end: head and feet.
    """

    tall: NDArray[np.float64]
    lateral: NDArray[np.float64]
    height: float
    top: NDArray[np.int64]
    bottom: NDArray[np.int64]


def rest_figure(skeleton: Skeleton) -> Figure | str:
    """The rest pose as a standing figure, or a sentence saying why it is none.

    A figure is mirror-symmetric across one plane (left and right); seen in
    that plane (from the side) it is tall and thin, and tall is its vertical.
    The mirror plane is the one of 259 through the body root that maps the
    body joints (reference roots left out, end sites in) closest onto
    themselves; the vertical is the first principal axis of the joints seen
    from the side, or the coordinate axis within 26 degrees of it (feet
    reaching forward tilt the principal axis). Needs 8 body joints, a joint with 3 children, a mirror
    misfit under 5% of the size and a side view 2x longer than deep.

    Computed once per skeleton (skeletons are immutable); the arrays of the result are read-only.
    """
    fig = _FIGURES.get(skeleton)
    if fig is None:
        fig = _rest_figure(skeleton)
        if not isinstance(fig, str):  # shared by every caller from now on: read-only
            for a in (fig.tall, fig.lateral, fig.top, fig.bottom):
                a.flags.writeable = False
        _FIGURES[skeleton] = fig
    return fig


def _rest_figure(skeleton: Skeleton) -> Figure | str:
    """:func:`rest_figure`, computed."""
    ref = reference_joints(skeleton)
    pos = rest_positions(skeleton)
    body = np.nonzero(~ref)[0]
    pts = pos[body] - pos[body_root(skeleton)]
    children = np.bincount(skeleton.parents[skeleton.parents >= 0], minlength=skeleton.num_joints)
    size = float(np.max(pts.max(axis=0) - pts.min(axis=0))) if len(pts) else 0.0
    if pts.shape[0] < 8 or children.max() < 3 or size <= 0:
        return f"{skeleton.num_joints} joints do not branch like a figure"
    # Rest poses are nearly always built on the axes: try those first, the whole hemisphere only if none fits.
    misfit = _mirror_misfit(pts, _MIRRORS[:3])
    if misfit.min() > 0.02 * size:
        misfit = _mirror_misfit(pts, _MIRRORS)
    best = int(np.argmin(misfit))
    if misfit[best] > 0.05 * size:
        return f"the rest pose has no left-right mirror plane (best misfit {misfit[best] / size:.0%} of its size)"
    lateral = _MIRRORS[best]
    side = pts - np.outer(pts @ lateral, lateral)  # the figure seen from the side
    values, vectors = np.linalg.eigh(np.cov(side.T))
    if values[-1] < 4.0 * values[-2]:  # spread (standard deviation) 2x longer than deep
        return "the rest pose is not clearly taller than deep"
    tall = vectors[:, -1]
    k = int(np.argmax(np.abs(tall)))
    if abs(tall[k]) >= 0.9:  # within 26 degrees of an axis: that axis (feet reaching forward tilt the principal one)
        tall = np.eye(3)[k]
    h = pts @ tall
    height = float(h.max() - h.min())
    top = body[h >= h.max() - 0.1 * height]
    bottom = body[h <= h.min() + 0.1 * height]
    return Figure(tall, lateral, height, top, bottom)


def guess_up_axis(skeleton: Skeleton, poses: NDArray[np.float64] | None = None) -> tuple[str, str]:
    """Guess a figure's up axis (Y or Z) from its rest pose.

    The rest pose's vertical (:func:`rest_figure`) picks its head and feet
    joints; in each of ``poses`` the direction from feet to head is the world
    vertical there (so a root rotation that stands a Y-up rest along Z, or one
    its children undo, is judged as the clip shows it). The up axis is Y or Z,
    whichever that direction lies along more (median over the poses). A
    skeleton that is no figure is Y, the BVH convention.

    Parameters
    ----------
    skeleton : Skeleton
    poses : ndarray, shape (N, J, 3), optional
        World joint positions of sampled frames; None judges the rest pose.

    Returns
    -------
    axis : {"Y", "Z"}
    how : str
        A sentence for ``info`` (``metadata["up_axis:how"]``).
    """
    fig = rest_figure(skeleton)
    if isinstance(fig, str):
        return "Y", f"guessed: {fig}, so Y (the convention)"
    if poses is None or len(poses) == 0:
        ups = fig.tall[None]
        seen = "the rest pose"
    else:
        ups = poses[:, fig.top].mean(axis=1) - poses[:, fig.bottom].mean(axis=1)  # (N, 3)
        ups = ups / np.maximum(np.linalg.norm(ups, axis=1, keepdims=True), 1e-300)
        seen = f"{len(poses)} pose{'s' if len(poses) != 1 else ''}, feet to head"
    along = np.median(np.abs(ups[:, [_AXIS["Y"], _AXIS["Z"]]]), axis=0)
    axis = "Z" if along[1] > along[0] else "Y"
    return axis, f"guessed from {seen}: up along {axis} (|cos| to Y {along[0]:.2f}, to Z {along[1]:.2f})"


#: The sample counts the guesses after a read ask for (:func:`guess_clip_up_axis`, then
#: :func:`mocapcompress.units.standing_height`): one forward-kinematics pass serves both.
_SHARED_COUNTS = (16, SAMPLE_FRAMES)


class _Sampled(NamedTuple):
    """World positions of a clip's sampled poses, for the arrays they were computed from."""

    rotations: weakref.ref[NDArray[np.float64]]
    translations: weakref.ref[NDArray[np.float64]]
    skeleton: weakref.ref[Skeleton]
    frames: NDArray[np.int64]  # (n,) sorted frame indices
    positions: NDArray[np.float64]  # (n, J, 3)


_last_sampled: _Sampled | None = None


def sample_poses(clip: Clip | KeyframedClip, count: int = SAMPLE_FRAMES) -> NDArray[np.float64]:
    """World joint positions of up to ``count`` stored poses spread over the clip, shape (n, J, 3).

    The unit and up-axis guesses of one read each sample the same clip (16 and 32 poses) and then
    take the skeleton's rest pose: for a clip without scales, the first call runs forward kinematics
    once over all of those poses and the rest pose together, and the next calls on the same arrays
    (metadata-only copies share them) take their rows. Each pose's positions come from the same
    operations whatever other poses share the pass, so the values are those of separate passes.
    """
    global _last_sampled
    idx = sample_frames(clip.rotations.shape[0], count)
    if clip.scales is not None:  # the scaled kinematics (matrix products) is left exactly as it was
        scales = clip.scales[idx]
        return kinematics.pose_positions(clip.skeleton, clip.rotations[idx], clip.translations[idx], scales)
    last = _last_sampled
    if (last is None or last.rotations() is not clip.rotations or last.translations() is not clip.translations
            or last.skeleton() is not clip.skeleton):
        last = None
    else:
        rows = np.minimum(np.searchsorted(last.frames, idx), len(last.frames) - 1)
        if not np.array_equal(last.frames[rows], idx):
            last = None
    if last is None:
        last = _last_sampled = _sample_shared(clip, idx)
        rows = np.searchsorted(last.frames, idx)
    return last.positions[rows]


def _sample_shared(clip: Clip | KeyframedClip, idx: NDArray[np.int64]) -> _Sampled:
    """One forward-kinematics pass over the rest pose and the poses of every shared sample count and ``idx``."""
    F = clip.rotations.shape[0]
    frames = np.concatenate([idx, *(sample_frames(F, n) for n in _SHARED_COUNTS)])
    frames = _distinct(np.sort(frames))
    sk = clip.skeleton
    fresh = sk not in _REST
    rotations = clip.rotations[frames]
    translations = clip.translations[frames]
    if fresh:  # the rest pose as one more row of the same pass
        rotations = np.concatenate([rotations, sk.rest_rotations[None]])
        translations = np.concatenate([translations, sk.offsets[None]])
    positions = kinematics.pose_positions(sk, rotations, translations)
    if fresh:
        _REST[sk] = _read_only(positions[-1].copy())
        positions = positions[:-1]
    return _Sampled(weakref.ref(clip.rotations), weakref.ref(clip.translations), weakref.ref(sk), frames,
                    _read_only(positions))


def guess_clip_up_axis(clip: Clip | KeyframedClip, count: int = 16) -> tuple[str, str]:
    """:func:`guess_up_axis` of ``clip``'s skeleton over ``count`` sampled poses of it."""
    return guess_up_axis(clip.skeleton, sample_poses(clip, count))
