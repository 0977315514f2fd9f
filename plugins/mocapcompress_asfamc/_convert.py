"""From Acclaim records to the data model: skeleton layout and local rotations.

Conventions (the Acclaim ones, column vectors):

- A bone's local frame is ``C``, the rotation of its ``axis`` angles applied
  in the ``axis`` order about fixed axes (``XYZ``: x first, so ``C = Rz Ry Rx``).
- The AMC rotation ``M`` is built the same way from the bone's rotation dofs
  in their ``dof`` order (``rx ry rz``: ``M = Rz Ry Rx``), and acts in the
  bone's own frame, so in the global-aligned rest frame the bone turns by
  ``L = C M C^-1``. A bone's world rotation is its parent's times ``L``.
- The root turns by ``C0 M0`` (preset ``orientation`` in the ``axis`` order,
  then its AMC rotations in their ``order``) and sits at ``position + T``.

Every joint frame is aligned with the global axes at rest (identity rest
rotations), so offsets are plain ASF vectors: a bone's joint sits at its
parent bone's tip (``length * direction`` from the parent joint), a joint per
bone plus one ``root``, and an end site at the tip of every leaf bone.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mocapcompress import rotations as rot
from mocapcompress.model import Clip, Skeleton

from ._asf import Asf

__all__ = ["Layout", "layout", "to_clip", "euler_order", "INCH"]

INCH = 0.0254  # metres; CMU (VICON BodyBuilder) lengths are inches times :units length
END_SUFFIX = "_end"


@dataclass(frozen=True)
class Layout:
    """How the ASF bones map onto model joints.

    ``bones[j]`` is the ASF name behind joint ``j`` (``"root"`` for the root,
    the leaf bone for its end site); ``skeleton`` the model skeleton.
    """

    skeleton: Skeleton
    bones: tuple[str, ...]
    channels: tuple[tuple[str, ...], ...]
    euler_orders: tuple[str, ...]
    axes: NDArray[np.float64]  # (J, 4) each joint's C, identity for end sites


def _fixed_axes(letters: str, angles: NDArray[np.float64], degrees: bool) -> NDArray[np.float64]:
    """Rotation about fixed axes in ``letters`` order (first letter applied first), ``(..., 4)``.

    Extrinsic rotations are scipy's lower-case orders; no letters is the identity.
    """
    if not letters:
        return np.broadcast_to(rot.IDENTITY, (*angles.shape[:-1], 4)).copy()
    shape = angles.shape[:-1]
    flat = angles.reshape(-1, len(letters))
    # Imported here: the plugin loads with the registry on every run, and scipy.spatial costs 0.2-0.45 s
    # to import, which a BVH -> glTF conversion should not pay.
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler(letters.lower(), flat, degrees=degrees).as_quat().reshape(*shape, 4)


def euler_order(dof: tuple[str, ...]) -> str:
    """The intrinsic order (``rotations`` upper-case convention) equal to a dof layout.

    Fixed-axes ``rx ry rz`` is intrinsic ``ZYX``. Axes a bone lacks have a
    zero angle, so they may go anywhere: ``ZYX`` is used whenever the bone's
    own axes fit it in sequence (every CMU bone), else they are appended.
    """
    return _complete("".join(d[1].upper() for d in dof if d in ("rx", "ry", "rz"))[::-1])


def _complete(letters: str) -> str:
    rest = iter("ZYX")
    if all(a in rest for a in letters):  # letters is a subsequence of ZYX
        return "ZYX"
    return letters + "".join(a for a in "ZYX" if a not in letters)


def layout(asf: Asf) -> Layout:
    """Joints in depth-first hierarchy order with their offsets, channels and frames."""
    names: list[str] = []
    parents: list[int] = []
    offsets: list[NDArray[np.float64]] = []
    is_end: list[bool] = []
    bones: list[str] = []
    channels: list[tuple[str, ...]] = []
    orders: list[str] = []
    axes: list[NDArray[np.float64]] = []
    root = asf.root
    root_axis = _fixed_axes(root.axis, root.orientation, asf.degrees)

    def add(name: str, bone: str, parent: int, offset: NDArray[np.float64], end: bool,
            ch: tuple[str, ...], order: str, axis: NDArray[np.float64]) -> int:
        names.append(name)
        parents.append(parent)
        offsets.append(offset)
        is_end.append(end)
        bones.append(bone)
        channels.append(ch)
        orders.append(order)
        axes.append(axis)
        return len(names) - 1

    rot_order = "".join(t[1] for t in root.order if t.startswith("R"))[::-1]
    add("root", "root", -1, root.position, False, root.order, _complete(rot_order), root_axis)
    taken = set(asf.bones) | {"root"}

    def visit(bone_name: str, parent: int, offset: NDArray[np.float64]) -> None:
        bone = asf.bones[bone_name]
        axis = _fixed_axes(bone.axis_order, bone.axis, asf.degrees)
        j = add(bone_name, bone_name, parent, offset, False, bone.dof, euler_order(bone.dof), axis)
        tip = bone.length * bone.direction
        kids = asf.children.get(bone_name, [])
        for kid in kids:
            visit(kid, j, tip)
        if not kids:
            end = bone_name + END_SUFFIX
            while end in taken:  # a bone could already be called "<leaf>_end"
                end += "_"
            taken.add(end)
            add(end, bone_name, j, tip, True, (), "ZYX", rot.IDENTITY)

    for kid in asf.children.get("root", []):
        visit(kid, 0, np.zeros(3))
    skeleton = Skeleton(tuple(names), np.array(parents), np.array(offsets), is_end=np.array(is_end))
    return Layout(skeleton, tuple(bones), tuple(channels), tuple(orders), np.array(axes))


def to_clip(
    asf: Asf, values: dict[str, NDArray[np.float64]], fps: float, degrees: bool, metadata: dict[str, Any]
) -> Clip:
    """The dense clip of AMC ``values`` (per bone, (F, n) in dof order) on ``asf``.

    Parameters
    ----------
    asf : Asf
    values : dict of str to ndarray, shape (F, n)
        Channel values per bone name, ``"root"`` included.
    fps : float
    degrees : bool
        Whether the AMC angles are degrees.
    metadata : dict
        Entries to add to the clip's own (units, channels, Euler orders).
    """
    lay = layout(asf)
    sk = lay.skeleton
    F = next(iter(values.values())).shape[0]
    J = sk.num_joints
    rotations = np.broadcast_to(rot.IDENTITY, (F, J, 4)).copy()
    translations = np.broadcast_to(sk.offsets, (F, J, 3)).copy()
    for j in range(J):  # loop over joints; every step is vectorised over frames
        if sk.is_end[j]:
            continue
        ch = lay.channels[j]
        v = values[lay.bones[j]]
        rot_idx = [i for i, c in enumerate(ch) if c.lower() in ("rx", "ry", "rz")]
        letters = "".join(ch[i][1] for i in rot_idx)
        m = _fixed_axes(letters, v[:, rot_idx], degrees)
        c = lay.axes[j]
        if j == 0:
            rotations[:, 0] = rot.multiply(c, m)
            for i, name in enumerate(ch):
                if name.startswith("T"):
                    translations[:, 0, "XYZ".index(name[1])] += v[:, i]
            continue
        rotations[:, j] = rot.multiply(rot.multiply(c, m), rot.conjugate(c))
        t_idx = [i for i, name in enumerate(ch) if name in ("tx", "ty", "tz")]
        if t_idx:
            # Translation dofs move the bone's start along its own axes.
            local = np.zeros((F, 3))
            for i in t_idx:
                local[:, "xyz".index(ch[i][1])] = v[:, i]
            translations[:, j] += rot.rotate(c, local)
        if "l" in ch:
            # Length dof: the bone stretches by l along its direction, moving its tip (the children).
            bone = asf.bones[lay.bones[j]]
            stretch = v[:, ch.index("l"), None] * bone.direction
            for k in sk.children(j):
                translations[:, k] += stretch
    meta = {
        **metadata,
        "asf:channels": lay.channels,
        "euler_orders": lay.euler_orders,
        "asf:axes": tuple(tuple(float(x) for x in q) for q in lay.axes),
    }
    return Clip(sk, fps, rot.normalize(rotations), translations, metadata=meta)
