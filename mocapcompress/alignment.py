"""A clip read back from a written file, put where its original stands: its joints, up axis and unit.

A writer changes the frame the values live in: glTF is +Y up and in
metres, a BVH keeps the source's unit, a USD stage its own ``metersPerUnit``. :func:`align_to` undoes
exactly what :func:`mocapcompress.orientation.reorient` and the unit did, so the file's playback can
be compared with the original's forward kinematics frame by frame.
"""

from __future__ import annotations

from typing import overload

import numpy as np
from numpy.typing import NDArray

from mocapcompress.model import Clip, KeyframedClip
from mocapcompress.orientation import reorient, up_axis_of

__all__ = ["align_to"]


def align_to(back: Clip | KeyframedClip, like: Clip | KeyframedClip, up_axis: str | None = None) -> KeyframedClip:
    """``back`` on ``like``'s skeleton, up axis and unit, same timeline.

    Parameters
    ----------
    back : Clip or KeyframedClip
        The clip read from a written file.
    like : Clip or KeyframedClip
        The original the file was written from.
    up_axis : {"Y", "Z"}, optional
        The up axis the file's values stand in: the writer's, or ``like``'s when the writer keeps the
        source's (BVH has none to declare, so its reader's ``metadata["up_axis"]`` is only a default).
        By default ``back``'s metadata. The unit likewise: a unit the reader had to guess was not
        in the file, which then holds ``like``'s.

    Returns
    -------
    KeyframedClip
        ``back``'s keys and interpolation; rotations ``(K, J, 4)``, translations ``(K, J, 3)`` (and
        scales and tangents when ``back`` has them) of ``like``'s joints in ``like``'s order, turned
        to ``like``'s up axis and scaled to its unit. Joints are matched by name; a file that renamed
        some (BVH names a leaf joint's end site after its parent) is matched by order when it has the
        same joints under the same parents.

    Raises
    ------
    ValueError
        With the reason, when ``back`` lacks one of ``like``'s joints, links them otherwise, or
        has another timeline.
    """
    kback = back if isinstance(back, KeyframedClip) else back.keyframed(np.arange(back.num_frames))
    idx = _joint_map(kback, like)
    if kback.num_frames != like.num_frames or not np.isclose(kback.fps, like.fps, rtol=1e-6):
        raise ValueError(f"the file plays {kback.num_frames} frames at {kback.fps:g} fps, "
                         f"the original {like.num_frames} at {like.fps:g}")
    if up_axis is not None:
        kback = kback.with_metadata(up_axis=up_axis)
    turned = reorient(kback, up_axis_of(like))
    # Values are in the file's unit (metres per unit in the metadata); the original's unit scales them back.
    unit_back, unit_like = turned.metadata.get("unit"), like.metadata.get("unit")
    k = 1.0
    if unit_back is not None and unit_like is not None and turned.metadata.get("unit:source") != "guess":
        k = float(unit_back) / float(unit_like)

    @overload
    def pick(values: NDArray[np.float64], scale: float = 1.0) -> NDArray[np.float64]: ...
    @overload
    def pick(values: None, scale: float = 1.0) -> None: ...
    def pick(values: NDArray[np.float64] | None, scale: float = 1.0) -> NDArray[np.float64] | None:
        """``like``'s joints of ``values`` (joints on the second-to-last axis), times ``scale``."""
        return None if values is None else values[..., idx, :] * scale

    return KeyframedClip(
        like.skeleton, like.fps, like.num_frames, turned.keys, pick(turned.rotations),
        pick(turned.translations, k), pick(turned.scales), turned.interpolation, dict(turned.metadata),
        rotation_tangents=pick(turned.rotation_tangents),
        translation_tangents=pick(turned.translation_tangents, k),
        scale_tangents=pick(turned.scale_tangents))


def _joint_map(back: KeyframedClip, like: Clip | KeyframedClip) -> NDArray[np.int64]:
    """Index in ``back`` of each of ``like``'s joints, shape (J,): by name, else by order (see :func:`align_to`)."""
    index = {n: i for i, n in enumerate(back.skeleton.names)}
    missing = [n for n in like.skeleton.names if n not in index]
    parents = like.skeleton.parents
    if missing:
        if back.num_joints == like.num_joints and np.array_equal(back.skeleton.parents, parents):
            return np.arange(like.num_joints)
        raise ValueError(f"the file has no joint {missing[0]!r}" + (f" (nor {len(missing) - 1} more)"
                                                                     if len(missing) > 1 else ""))
    idx = np.array([index[n] for n in like.skeleton.names], np.int64)
    theirs = back.skeleton.parents[idx]
    ours = np.where(parents >= 0, idx[np.maximum(parents, 0)], -1)
    if not np.array_equal(theirs, ours):
        j = int(np.nonzero(theirs != ours)[0][0])
        raise ValueError(f"joint {like.skeleton.names[j]!r} has another parent in the file")
    return idx
