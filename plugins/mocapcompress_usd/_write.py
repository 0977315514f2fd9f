"""UsdSkel writer: SkelRoot, Skeleton, sparse SkelAnimations and an optional figure mesh.

Layout of the written stage (``NAME`` is the output file's stem made a valid
identifier)::

    /NAME                     SkelRoot (defaultPrim)
    /NAME/Skeleton            Skeleton + SkelBindingAPI (skel:animationSource: the first animation)
    /NAME/Skeleton/Animation  SkelAnimation, time samples at the key frames only
    /NAME/Figure              Mesh + SkelBindingAPI (mesh=true)

Several animations (a glTF file's, ``others=``) become one SkelAnimation each
under the Skeleton, named by the take's ``metadata["animation"]`` made a valid,
unique prim name (``/NAME/Skeleton/Survey``, ``/NAME/Skeleton/Walk``, ...); the
skeleton is bound to the first, and the stage's range covers the longest.

Time code ``k`` is frame ``k``: ``timeCodesPerSecond = framesPerSecond = fps``
(the first animation's) and the range is ``0 .. num_frames - 1``, so UsdSkel's
linear interpolation of the key samples (slerp for quatf, lerp otherwise) is
:meth:`KeyframedClip.sample`. A further animation at another rate has its key
``k`` at time code ``k * fps / its fps`` (the same second).
"""

from __future__ import annotations

import os
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mocapcompress.errors import MocapError, OptionError, UnsupportedFeatureError
from mocapcompress.figure import BoneStyle, bone_figure, skeleton_extent
from mocapcompress.model import KeyframedClip
from mocapcompress.orientation import reorient

from ._common import pxr_modules, trs_to_matrices

__all__ = ["write_usd", "joint_paths", "animation_names", "DEFAULT_METERS_PER_UNIT"]

# USD's own fallback for metersPerUnit (centimetres): writing it changes nothing for a reader.
DEFAULT_METERS_PER_UNIT = 0.01


def write_usd(
    path: str | os.PathLike[str],
    kclip: KeyframedClip,
    *,
    stage: Callable[[str | os.PathLike[str]], Path],
    up_axis: str = "",
    meters_per_unit: float = 0.0,
    mesh: bool = True,
    others: tuple[KeyframedClip, ...] = (),
) -> None:
    """Write ``kclip`` (and ``others``) as UsdSkel to ``stage(path)``; the suffix picks usda, usdc or usdz.

    Parameters
    ----------
    path : str or PathLike
        Final output path (``.usda``, ``.usdc``, ``.usd`` or ``.usdz``).
    kclip : KeyframedClip
    stage : callable
        The host's staging function; the only place bytes are written.
    up_axis : {"", "Y", "Z"}
        Stage ``upAxis``; empty means the clip's own (``metadata["up_axis"]``, else the
        older ``usd:upAxis``, else Y). An axis other than the clip's converts the clip
        (:func:`mocapcompress.orientation.reorient` turns its roots), so the figure
        stands up along the stage's axis.
    meters_per_unit : float
        Stage ``metersPerUnit``; 0 means ``metadata["unit"]`` (the host always
        settles one), else 0.01.
    mesh : bool
        Add the skinned figure mesh (one bone per joint segment).
    others : tuple of KeyframedClip
        Further animations of the same skeleton: one SkelAnimation each.
    """
    px = pxr_modules()
    path = Path(path)
    takes = [_linear(path, k) for k in (kclip, *others)]
    for i, other in enumerate(takes[1:], 1):
        if other.skeleton.names != takes[0].skeleton.names or not np.array_equal(other.skeleton.parents,
                                                                                  takes[0].skeleton.parents):
            raise MocapError(f"{path}: animation {i} has another skeleton than the first; one USD Skeleton "
                             "holds the animations of one skeleton")
    kclip = takes[0]
    source_axis = str(kclip.metadata.get("up_axis") or kclip.metadata.get("usd:upAxis") or "Y").upper()
    axis = (up_axis or source_axis).upper()
    if axis not in ("Y", "Z"):
        if up_axis:
            raise OptionError(f"writer 'usd': option up_axis={up_axis!r} must be Y or Z")
        source = kclip.metadata.get("source") or "the input"
        raise UnsupportedFeatureError(
            f"the clip's up axis {source_axis!r} (from {source}) is not one USD allows "
            "(Y or Z); pass -o up_axis=Y or -o up_axis=Z to declare one", path)
    if axis != source_axis:
        if source_axis not in ("Y", "Z"):
            raise UnsupportedFeatureError(f"the clip's up axis {source_axis!r} cannot be converted to {axis}", path)
        # Convert, not relabel: the roots turn so the figure stands along the stage's up axis.
        takes = [reorient(t.with_metadata(up_axis=source_axis), axis) for t in takes]
        kclip = takes[0]
    mpu = float(meters_per_unit) or float(kclip.metadata.get("unit") or DEFAULT_METERS_PER_UNIT)
    if not np.isfinite(mpu) or mpu <= 0:
        raise OptionError(f"writer 'usd': option meters_per_unit={meters_per_unit!r} must be positive")
    for t in takes:
        _check_values(path, t)
    usd_stage = build_stage(px, kclip, path.stem, axis, mpu, mesh, others=tuple(takes[1:]))
    suffix = path.suffix.lower()
    if suffix == ".usdz":
        _write_usdz(px, usd_stage, path, stage)
    else:
        out = stage(path)
        _export(px, usd_stage, out, path, "write the layer")


def _linear(path: Path, kclip: KeyframedClip) -> KeyframedClip:
    """``kclip`` as keys UsdSkel plays back as they are: linear (a cubic clip becomes every frame)."""
    if kclip.interpolation == "cubic":
        # UsdSkel has no cubic time samples: the densest faithful linear equivalent is every frame.
        warnings.warn(f"{path.name}: USD time samples play back linearly; the cubic keys are written as "
                      f"every frame of their playback ({kclip.num_frames} samples instead of {kclip.num_keys} keys)",
                      UserWarning, stacklevel=4)
        dense = kclip.sample()
        kclip = dense.keyframed(np.arange(dense.num_frames))
    elif kclip.interpolation != "linear":
        raise UnsupportedFeatureError(
            f"UsdSkel plays time samples back linearly; {kclip.interpolation!r} keys would not reproduce the clip", path
        )
    return kclip


def _export(px: dict[str, Any], usd_stage: Any, out: Path, path: Path, what: str) -> None:
    """Export the root layer to ``out`` (see :func:`_usd_call`)."""
    _usd_call(px, lambda: usd_stage.GetRootLayer().Export(str(out)), out, path, what)


def _usd_call(px: dict[str, Any], call: Callable[[], Any], out: Path, path: Path, what: str) -> None:
    """``call()``, a usd-core write to ``out`` returning success; usd-core's diagnostics (a full disk: six
    lines of C++ messages on stderr) captured into one MocapError naming the final ``path``."""
    delegate = px["UsdUtils"].CoalescingDiagnosticDelegate()
    try:
        ok, error = bool(call()), ""
    except px["Tf"].ErrorException as exc:
        ok, error = False, str(exc)
    notes = [str(d.commentary) for d in delegate.TakeUncoalescedDiagnostics()]
    del delegate
    if not ok:
        raise MocapError(f"{path}: usd-core could not {what}{_reason(error, notes, out, path)}")


def _reason(error: str, notes: list[str], out: Path, path: Path) -> str:
    """The most telling diagnostic, on one line, naming the output rather than its temporary."""
    import re

    texts = [t for t in [error, *notes] if t.strip()]
    if not texts:
        return ""
    text = " ".join(texts).replace(str(out), str(path))
    text = re.sub(r"pxrInternal_v\w+?__pxrReserved__::", "", text)
    m = re.search(r"(No space left on device|File too large|Disk quota exceeded|Permission denied|"
                  r"Read-only file system)", text)
    if m:
        return f": {m.group(1)}"
    first = re.sub(r"\s+", " ", texts[0].replace(str(out), str(path))).strip()
    return f": {first[:300]}"


def _check_values(path: Path, kclip: KeyframedClip) -> None:
    """Refuse, before writing, what the USD reader refuses: values that are not finite in the file's types.

    Translations and rotations are written as float32 and scales as half (float16), so 1e300 (or a
    scale of 1e5) would become infinity in the file.
    """
    arrays = [("translation", kclip.translations, np.float32), ("rotation", kclip.rotations, np.float32),
              ("rest offset", kclip.skeleton.offsets[None], np.float64)]
    if kclip.scales is not None:
        arrays.append(("scale", kclip.scales, np.float16))
    with np.errstate(over="ignore", invalid="ignore"):
        for what, values, dtype in arrays:
            bad = ~np.isfinite(values.astype(dtype))
            if bad.any():
                k, j = (int(v) for v in np.argwhere(bad)[0][:2])
                where = "" if what == "rest offset" else f" at key frame {kclip.keys[k]}"
                kind = "float32" if dtype == np.float32 else "half" if dtype == np.float16 else "float64"
                raise UnsupportedFeatureError(
                    f"the {what} of joint {kclip.skeleton.names[j]!r}{where} is not finite as a USD {kind} "
                    f"({values[k, j].tolist()}); the USD reader would refuse the file", path)


def _write_usdz(px: dict[str, Any], usd_stage: Any, path: Path, stage: Callable[..., Path]) -> None:
    """A usdz package: export a .usdc into a private temporary folder, then package it."""
    out = stage(path)
    with tempfile.TemporaryDirectory(prefix="mocapcompress-usdz-") as tmp:
        inner = Path(tmp) / (_identifier(px, path.stem) + ".usdc")
        _export(px, usd_stage, inner, path, "write the layer")
        _usd_call(px, lambda: px["UsdUtils"].CreateNewUsdzPackage(px["Sdf"].AssetPath(str(inner)), str(out)),
                  out, path, "create the usdz package")


def _identifier(px: dict[str, Any], text: str) -> str:
    return px["Tf"].MakeValidIdentifier(text or "Clip")


def joint_paths(px: dict[str, Any], names: tuple[str, ...], parents: NDArray[np.int64]) -> list[str]:
    """UsdSkel joint paths (``Hips/Spine/Neck``) from names made valid identifiers, unique per joint."""
    paths: list[str] = []
    used: set[str] = set()
    for j, (name, p) in enumerate(zip(names, parents, strict=True)):
        leaf = _identifier(px, name)
        full = leaf if p < 0 else f"{paths[p]}/{leaf}"
        if full in used:  # two names that became the same identifier
            full = f"{full}_{j}"
        used.add(full)
        paths.append(full)
    return paths


def _rest_matrices(kclip: KeyframedClip) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Local rest (restTransforms) and skeleton-space rest (bindTransforms) matrices, (J, 4, 4) each."""
    sk = kclip.skeleton
    local = trs_to_matrices(sk.offsets, sk.rest_rotations)
    world = local.copy()
    for j, p in enumerate(sk.parents):
        if p >= 0:
            world[j] = local[j] @ world[p]  # row-vector: child first, then parent
    return local, world


def animation_names(px: dict[str, Any], takes: list[KeyframedClip]) -> list[str]:
    """SkelAnimation prim names: ``Animation`` for one take; else each take's ``metadata["animation"]`` (or
    ``Animation_I``) made a valid identifier, unique among them and never ``Figure``."""
    if len(takes) == 1:
        return ["Animation"]
    out: list[str] = []
    for i, t in enumerate(takes):
        name = t.metadata.get("animation")
        base = _identifier(px, name if isinstance(name, str) and name else f"Animation_{i}")
        candidate, n = base, 1
        while candidate in out:
            candidate, n = f"{base}_{n}", n + 1
        out.append(candidate)
    return out


def build_stage(px: dict[str, Any], kclip: KeyframedClip, stem: str, up_axis: str, mpu: float, mesh: bool,
                others: tuple[KeyframedClip, ...] = ()) -> Any:
    """The complete stage, in memory (one SkelAnimation per take: ``kclip`` and ``others``)."""
    Usd, UsdGeom, UsdSkel, Vt = px["Usd"], px["UsdGeom"], px["UsdSkel"], px["Vt"]
    sk = kclip.skeleton
    st = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(st, UsdGeom.Tokens.y if up_axis == "Y" else UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(st, mpu)
    st.SetTimeCodesPerSecond(kclip.fps)
    st.SetFramesPerSecond(kclip.fps)
    takes = [kclip, *others]
    start = start_time_code(kclip)
    st.SetStartTimeCode(start)
    st.SetEndTimeCode(start + max((t.num_frames - 1) * kclip.fps / t.fps for t in takes))
    st.GetRootLayer().documentation = "Written by mocapcompress: " + "; ".join(
        f"{t.num_keys} key frames of {t.num_frames}" for t in takes)

    root = UsdSkel.Root.Define(st, "/" + _identifier(px, stem))
    st.SetDefaultPrim(root.GetPrim())
    skel = UsdSkel.Skeleton.Define(st, root.GetPath().AppendChild("Skeleton"))
    anims = [UsdSkel.Animation.Define(st, skel.GetPath().AppendChild(n)) for n in animation_names(px, takes)]
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anims[0].GetPath()])

    paths = joint_paths(px, sk.names, sk.parents)
    tokens = Vt.TokenArray(paths)
    local_rest, world_rest = _rest_matrices(kclip)
    skel.CreateJointsAttr(tokens)
    skel.CreateJointNamesAttr(Vt.TokenArray(list(sk.names)))
    skel.CreateRestTransformsAttr(Vt.Matrix4dArray.FromNumpy(local_rest))
    skel.CreateBindTransformsAttr(Vt.Matrix4dArray.FromNumpy(world_rest))
    if np.any(sk.is_end):
        # End sites stay joints; this keeps the flag for a round trip through this project.
        ends = [p for p, e in zip(paths, sk.is_end, strict=True) if e]
        skel.GetPrim().SetCustomDataByKey("mocapcompress:endSites", Vt.TokenArray(ends))

    for anim, take in zip(anims, takes, strict=True):
        anim.CreateJointsAttr(tokens)
        _author_samples(px, st, anim, take, kclip.fps / take.fps, start)
        method = take.metadata.get("compress:method") or (take.metadata.get("compress:stats") or {}).get("method")
        if method:
            # Says the samples are a key selection: a later convert keeps them instead of compressing again.
            anim.GetPrim().SetCustomDataByKey("mocapcompress:method", str(method))
    if mesh:
        _add_figure(px, st, root, skel, world_rest[:, 3, :3], sk.parents)
    return st


def start_time_code(kclip: KeyframedClip) -> float:
    """The stage's startTimeCode for ``kclip`` (time codes are frames here: timeCodesPerSecond is the fps).

    A clip read from USD keeps its stage's start (``usd:startTimeCode``, converted from that stage's
    timeCodesPerSecond), moved by the frames trimming cut from its front (``trim:first_frame``), so a
    USD -> USD conversion stays in sync with the source stage and its soundtrack. Otherwise 0.
    """
    meta = kclip.metadata
    start, tcps = meta.get("usd:startTimeCode"), meta.get("usd:timeCodesPerSecond")
    frames = 0.0
    if isinstance(start, int | float) and np.isfinite(start):
        per_frame = kclip.fps / float(tcps) if isinstance(tcps, int | float) and tcps > 0 else 1.0
        frames = float(start) * per_frame
    first = meta.get("trim:first_frame")
    if isinstance(first, int | float) and np.isfinite(first):
        frames += float(first)
    return frames


def _author_samples(px: dict[str, Any], st: Any, anim: Any, kclip: KeyframedClip, codes_per_frame: float = 1.0,
                    start: float = 0.0) -> None:
    """Time samples at the key frames only (time code ``start + key * codes_per_frame``), written at the Sdf
    level inside one change block."""
    Sdf, Vt = px["Sdf"], px["Vt"]
    t_attr = anim.CreateTranslationsAttr()
    r_attr = anim.CreateRotationsAttr()
    s_attr = anim.CreateScalesAttr()
    translations = kclip.translations.astype(np.float32)
    rotations = kclip.rotations.astype(np.float32)  # xyzw, GfQuatf's memory order
    layer = st.GetRootLayer()
    t_path, r_path, s_path = t_attr.GetPath(), r_attr.GetPath(), s_attr.GetPath()
    if kclip.scales is None:
        s_attr.Set(Vt.Vec3hArray.FromNumpy(np.ones((kclip.num_joints, 3), np.float16)))
        scales = None
    else:
        scales = kclip.scales.astype(np.float16)  # the schema's half3; exact for scales like 1, 0.5, 2
    with Sdf.ChangeBlock():
        codes = start + (kclip.keys.astype(np.float64) if codes_per_frame == 1.0 else kclip.keys * codes_per_frame)
        for i, k in enumerate(codes.tolist()):
            layer.SetTimeSample(t_path, k, Vt.Vec3fArray.FromNumpy(translations[i]))
            layer.SetTimeSample(r_path, k, Vt.QuatfArray.FromNumpy(rotations[i]))
            if scales is not None:
                layer.SetTimeSample(s_path, k, Vt.Vec3hArray.FromNumpy(scales[i]))


def _add_figure(
    px: dict[str, Any], st: Any, root: Any, skel: Any, positions: NDArray[np.float64], parents: NDArray[np.int64]
) -> None:
    UsdGeom, UsdSkel, Vt, Gf = px["UsdGeom"], px["UsdSkel"], px["Vt"], px["Gf"]
    # Only bones between distinct positions: strictly longer than a millionth of the skeleton's
    # extent, so the shortest drawn is the next float up.
    shortest = 1e-6 * max(skeleton_extent(positions), 1e-12)
    figure = bone_figure(parents, positions, BoneStyle.WIDE, float(np.nextafter(shortest, np.inf)))
    if not len(figure):  # a single joint, or all at one point: no figure
        return
    points, tris, joints = figure.points, figure.triangles, figure.joints.astype(np.int32)
    mesh = UsdGeom.Mesh.Define(st, root.GetPath().AppendChild("Figure"))
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(points.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(tris), 3, np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(tris.reshape(-1).astype(np.int32)))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateDoubleSidedAttr(True)
    lo, hi = points.min(axis=0), points.max(axis=0)
    mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, lo)), Gf.Vec3f(*map(float, hi))]))
    mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set(Vt.Vec3fArray([Gf.Vec3f(0.7, 0.7, 0.75)]))
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    binding.CreateJointIndicesPrimvar(False, 1).Set(Vt.IntArray.FromNumpy(joints))
    binding.CreateJointWeightsPrimvar(False, 1).Set(Vt.FloatArray.FromNumpy(np.ones(len(joints), np.float32)))
    binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1.0))
