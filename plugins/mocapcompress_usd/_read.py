"""UsdSkel reader: one Skeleton and its bound SkelAnimation, through UsdSkel's own queries.

Joint transforms come from ``UsdSkel.Cache`` -> ``SkeletonQuery`` ->
``AnimQuery`` so binding resolution (``skel:animationSource`` inherited down
the SkelRoot, instancing) and joint-order mapping are UsdSkel's, not ours.
Results are in *skeleton space*: the Skeleton prim's own transform and its
ancestors' (an animated SkelRoot xform) are not baked into the joints.
"""

from __future__ import annotations

import os
import re
import shutil
import stat
import tempfile
import warnings
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mocapcompress import rotations as rot
from mocapcompress.atomic import timeline_too_large
from mocapcompress.errors import FormatError, UnsupportedFeatureError
from mocapcompress.model import Clip, KeyframedClip, Skeleton

from ._common import SHEAR_TOLERANCE, matrices_to_trs, pxr_modules

__all__ = ["read_usd", "find_skeletons"]

USD_SUFFIXES = (".usda", ".usdc", ".usdz", ".usd")

# Time samples closer than this (in frames) to an integer frame count as on the grid.
GRID_TOLERANCE = 1e-6
#: Frame and time-code rates outside this range are refused as absurd (see docs/hardening.md).
RATE_RANGE = (1e-3, 1e5)
#: Most frames an off-grid animation is resampled to (each costs a UsdSkel evaluation).
MAX_RESAMPLED = 10**6
#: Authored joint quaternions shorter than this are refused; longer ones are normalised.
MIN_QUAT_NORM = 1e-6


def read_usd(path: str | os.PathLike[str], skeleton: str = "", allow_external: bool = False,
             root_only: bool = False) -> Clip | KeyframedClip:
    """Read the animation of one Skeleton.

    Sublayers, references, payloads and value clips are followed only to
    regular files inside the model's folder (the folder of ``path``, and
    below): usd-core itself would open any path, a FIFO (hanging the read) or
    a device included. Every layer is checked before the stage is composed.

    Parameters
    ----------
    path : str or PathLike
        A ``.usda``, ``.usdc``, ``.usd`` or ``.usdz`` file.
    skeleton : str
        Prim path of the Skeleton to read; empty (default) reads the first
        Skeleton, in stage traversal order, that has joints and a bound
        SkelAnimation driving them.
    allow_external : bool
        Also follow layers outside the model's folder (still regular files only).
    root_only : bool
        Compose the root layer alone: its sublayers, references, payloads and
        value clips are not opened at all.

    Returns
    -------
    KeyframedClip or Clip
        A KeyframedClip with a key at every joint-transform time sample when
        the samples lie on the frame grid (``framesPerSecond``); otherwise a
        dense Clip sampled through UsdSkel at ``framesPerSecond``.
    """
    px = pxr_modules()
    policy = _Policy(Path(path).absolute().parent, allow_external, root_only)
    if Path(path).suffix.lower() in USD_SUFFIXES:
        return _diagnosed(px, path, lambda: _guarded(px, path, path, skeleton, policy))
    # Found by content sniffing: usd-core picks the file format by extension, so read a copy named for it.
    with open(path, "rb") as f:
        head = f.read(8)
    suffix = ".usdc" if head.startswith(b"PXR-USDC") else ".usdz" if head.startswith(b"PK") else ".usda"
    with tempfile.TemporaryDirectory(prefix="mocapcompress-usd-") as tmp:
        copy = Path(tmp) / (Path(path).stem + suffix)
        shutil.copyfile(path, copy)
        try:
            return _diagnosed(px, path, lambda: _guarded(px, path, copy, skeleton, policy))
        except FormatError as exc:  # name the file the user gave, not the copy
            raise type(exc)(exc.message.replace(str(copy), str(path)), path, exc.line, exc.column) from None


class _Policy:
    """Which layers a read may open: regular files, inside ``folder`` unless ``allow_external``."""

    def __init__(self, folder: Path, allow_external: bool, root_only: bool) -> None:
        self.folder = Path(os.path.realpath(folder))
        self.allow_external = allow_external
        self.root_only = root_only


def _diagnosed(px: dict[str, Any], path: str | os.PathLike[str], read: Any) -> Clip | KeyframedClip:
    """Run ``read`` with usd-core's diagnostics captured (they would print lines of their own on stderr).

    A failed read carries the first diagnostic in its one-line message when it has none of its own;
    a successful one turns them into one warning (shown with ``-v``, silenced by ``-q``).
    """
    delegate = px["UsdUtils"].CoalescingDiagnosticDelegate()
    try:
        clip = read()
    finally:
        notes = _notes(delegate)
        del delegate
    if notes:
        warnings.warn(f"{path}: usd-core: {'; '.join(notes[:3])}"
                      + (f" (and {len(notes) - 3} more)" if len(notes) > 3 else ""), UserWarning, stacklevel=3)
    return clip


def _notes(delegate: Any) -> list[str]:
    """The captured diagnostics, one line each, without usd-core's internal namespaces."""
    out = []
    for d in delegate.TakeUncoalescedDiagnostics():
        text = re.sub(r"pxrInternal_v\w+?__pxrReserved__::", "", str(d.commentary)).replace("\n", " ").strip()
        if text and text not in out:
            out.append(text)
    return out


def _check_layers(px: dict[str, Any], path: str | os.PathLike[str], real: str | os.PathLike[str],
                  policy: _Policy) -> list[Any]:
    """Open every layer the stage would compose, refusing non-regular files and (by default) outside ones.

    Returns the opened layers: held while the stage is open, so usd-core composes these very
    layers (found in its registry) instead of resolving the paths again.
    """
    Sdf, UsdUtils = px["Sdf"], px["UsdUtils"]
    root = Sdf.Layer.FindOrOpen(os.fspath(real))
    if root is None:
        raise FormatError("not a readable USD file", path)
    held, queue, seen = [root], [root], {root.identifier}
    package = os.path.realpath(os.fspath(real))
    while queue:
        layer = queue.pop()
        try:
            sub, refs, payloads = UsdUtils.ExtractExternalReferences(layer.identifier)
        except px["Tf"].ErrorException:
            sub, refs, payloads = [], [], []
        assets = [*layer.subLayerPaths, *layer.GetCompositionAssetDependencies(), *sub, *refs, *payloads]
        for asset in dict.fromkeys(str(a) for a in assets if str(a)):
            absolute = layer.ComputeAbsolutePath(asset) if not asset.startswith("/") else asset
            outer = absolute.split("[", 1)[0]
            if "[" in absolute and os.path.realpath(outer) == package:
                continue  # a layer inside the usdz being read: checked with the archive
            if not _is_layer(px, outer):
                continue  # a texture or other asset: composition never opens it
            _refuse(path, asset, outer, policy, _line_of_asset(real, asset) if layer is root else None,
                    "" if layer is root else f" (named in the layer {layer.identifier})")
            if not os.path.exists(outer) or absolute in seen:
                continue  # a missing one usd-core reports itself (a captured diagnostic)
            seen.add(absolute)
            opened = Sdf.Layer.FindOrOpen(absolute)
            if opened is not None:
                held.append(opened)
                queue.append(opened)
    return held


def _is_layer(px: dict[str, Any], asset: str) -> bool:
    """Whether usd-core would open ``asset`` as a layer (it picks the file format by the extension)."""
    ext = Path(asset).suffix.lstrip(".").lower()
    return bool(ext) and px["Sdf"].FileFormat.FindByExtension(ext) is not None


def _line_of_asset(path: str | os.PathLike[str], asset: str) -> int | None:
    """Line of the first ``@asset@`` in a .usda file (None for binary layers or when absent)."""
    if Path(path).suffix.lower() != ".usda":
        return None
    text = Path(path).read_text(encoding="utf-8", errors="replace")
    at = text.find(f"@{asset}@")
    return None if at < 0 else text.count("\n", 0, at) + 1


def _refuse(path: str | os.PathLike[str], asset: str, absolute: str, policy: _Policy, line: int | None = None,
            where: str = "") -> None:
    """Raise when ``absolute`` (the asset ``asset`` of a layer) is not a file the read may open."""
    try:
        st = os.stat(absolute)
    except (OSError, ValueError):
        st = None
    if st is not None and not stat.S_ISREG(st.st_mode):
        kind = ("a FIFO" if stat.S_ISFIFO(st.st_mode) else "a folder" if stat.S_ISDIR(st.st_mode)
                else "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode) else "a socket"
                if stat.S_ISSOCK(st.st_mode) else "not a regular file")
        raise FormatError(f"refusing to open the layer @{asset}@{where}: {absolute} is {kind}, not a regular file",
                          path, line)
    real = Path(os.path.realpath(absolute))
    if not policy.allow_external and policy.folder != real and policy.folder not in real.parents:
        raise FormatError(f"refusing to open the layer @{asset}@{where}: {absolute} is outside the model's folder "
                          f"{policy.folder} (reader option allow_external=true follows it)", path, line)


def _root_only(px: dict[str, Any], path: str | os.PathLike[str], real: str | os.PathLike[str]) -> Any:
    """An in-memory copy of the root layer without sublayers, references, payloads or value clips."""
    Sdf = px["Sdf"]
    root = Sdf.Layer.FindOrOpen(os.fspath(real))
    if root is None:
        raise FormatError("not a readable USD file", path)
    copy = Sdf.Layer.CreateAnonymous(".usda")
    copy.TransferContent(root)
    copy.subLayerPaths.clear()

    def strip(spec_path: Any) -> None:
        spec = copy.GetObjectAtPath(spec_path)
        if isinstance(spec, Sdf.PrimSpec):
            spec.referenceList.ClearEdits()
            spec.payloadList.ClearEdits()
            if "clips" in spec.ListInfoKeys():
                spec.ClearInfo("clips")

    copy.Traverse(Sdf.Path.absoluteRootPath, strip)
    return copy


def _guarded(px: dict[str, Any], path: str | os.PathLike[str], real: str | os.PathLike[str], skeleton: str,
             policy: _Policy) -> Clip | KeyframedClip:
    """Open ``real`` and read it; usd-core reads binary (crate) values lazily, so a corrupt value
    raises during traversal, well after the stage opened."""
    try:
        _check_text(real)
        if policy.root_only:
            held = [_root_only(px, path, real)]
        else:
            held = _check_layers(px, path, real, policy)
        stage = _open(px, path, held[0])
        return _read_stage(px, path, stage, skeleton)
    except px["Tf"].ErrorException as exc:
        raise _open_error(_error_text(exc), path) from None


def _read_stage(px: dict[str, Any], path: str | os.PathLike[str], stage: Any, skeleton: str) -> Clip | KeyframedClip:
    cache = px["UsdSkel"].Cache()
    predicate = px["Usd"].TraverseInstanceProxies()
    skels = find_skeletons(stage, cache, predicate)
    if skeleton:
        prim = stage.GetPrimAtPath(skeleton) if px["Sdf"].Path.IsValidPathString(skeleton) else None
        if not prim or not prim.IsA(px["UsdSkel"].Skeleton):
            known = ", ".join(str(s.GetPath()) for s in skels) or "none"
            raise FormatError(f"skeleton={skeleton}: no Skeleton prim at that path (Skeletons: {known})", path)
        skels = [px["UsdSkel"].Skeleton(prim)]
    if not skels:
        raise UnsupportedFeatureError("the stage has no Skeleton prim, so no joint animation to read", path)
    problems = []
    for skel in skels:
        query = cache.GetSkelQuery(skel)
        problem = _problem(px, skel, query)
        if problem is None:
            return _read_skeleton(px, stage, path, skel, query)
        problems.append(problem)
    if len(problems) == 1:
        raise UnsupportedFeatureError(problems[0], path)
    raise UnsupportedFeatureError("no Skeleton has joint animation to read: " + "; ".join(problems), path)


def _open(px: dict[str, Any], path: str | os.PathLike[str], layer: Any) -> Any:
    """The stage composed on the (already checked) root ``layer``."""
    stage = px["Usd"].Stage.Open(layer)
    if stage is None:
        raise FormatError("not a readable USD file", path)
    return stage


def _check_text(path: str | os.PathLike[str]) -> None:
    """A .usda layer must be UTF-8: name the line and column of the first bad byte (usd-core cannot).

    A .usdz must be an intact zip: its CRCs are checked first, since usd-core can spend
    a long time on a corrupted binary layer inside before giving up.
    """
    if Path(path).suffix.lower() == ".usdz":
        try:
            with zipfile.ZipFile(path) as archive:
                bad = archive.testzip()
        except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, ValueError, EOFError) as exc:
            raise FormatError(f"not a readable USD file: not an intact usdz (zip) archive ({exc})", path) from None
        if bad is not None:
            raise FormatError(f"not a readable USD file: usdz member {bad!r} is corrupt (CRC mismatch)", path)
        return
    if Path(path).suffix.lower() != ".usda":
        return
    data = Path(path).read_bytes()
    try:
        data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        column = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise FormatError(f"not a readable USD file: byte 0x{data[exc.start]:02x} is not UTF-8 text",
                          path, line, column) from None


def _error_text(exc: BaseException) -> str:
    """The text of a Tf.ErrorException; its ``str`` fails when the parser quotes undecodable bytes."""
    try:
        return str(exc)
    except UnicodeDecodeError:
        parts = []
        for err in exc.args:
            try:
                parts.append(str(getattr(err, "commentary", err)))
            except UnicodeDecodeError:
                continue
        return "\n".join(parts)


def _open_error(text: str, path: str | os.PathLike[str]) -> FormatError:
    """A FormatError from usd-core's error text, with the parser's line and column when it gives them."""
    text = re.sub(r"pxrInternal_v\w+?__pxrReserved__::", "", text)
    where = re.search(r":(\d+):(\d+): (.+)", text)
    if where:
        message = where.group(3).strip().rstrip("'").strip()
        message = re.sub(r"\bSdf_\w+::", "", message)
        return FormatError(f"not a readable USD file: {message}", path, int(where.group(1)), int(where.group(2)))
    prop = re.search(r"</[^>]*\.([\w:]+)>", text)
    line = _line_of_property(path, prop.group(1)) if prop else None
    if prop and line is not None:  # the parser names the property, not the line: find where it is authored
        message = re.search(r": '([^\n]+?)(?: at '[^\n]*)? in </", text)
        other = re.search(r"@[^@\n]*@</[^>]*> ([^\n']+)", text)  # '@layer@</Prim.prop> is not a relationship'
        detail = message.group(1).strip() if message else other.group(1).strip() if other else "parse error"
        return FormatError(f"not a readable USD file: {detail} (property {prop.group(1)})", path, line)
    if "is not a valid usda layer" in text:  # the first line is not the '#usda 1.0' header
        return FormatError("not a readable USD file: the first line must be the '#usda 1.0' header", path, 1, 1)
    reason = re.findall(r": '([^\n]+)'", text)
    return FormatError(f"not a readable USD file: {reason[-1] if reason else text.strip() or 'unknown error'}", path)


def _line_of_property(path: str | os.PathLike[str], name: str) -> int | None:
    """Line of the first ``name =`` in a .usda file (None for binary layers or when absent)."""
    if Path(path).suffix.lower() != ".usda":
        return None
    text = Path(path).read_text(encoding="utf-8", errors="replace")
    at = re.search(rf"(?<![\w:]){re.escape(name)}\s*(?:\.\w+\s*)?=", text)
    return None if at is None else text.count("\n", 0, at.start()) + 1


def find_skeletons(stage: Any, cache: Any, predicate: Any) -> list[Any]:
    """Populate ``cache`` from every SkelRoot; return every Skeleton in traversal order."""
    from pxr import Usd, UsdSkel

    skels = []
    for prim in Usd.PrimRange(stage.GetPseudoRoot(), predicate):
        if prim.IsA(UsdSkel.Root):
            cache.Populate(UsdSkel.Root(prim), predicate)
        if prim.IsA(UsdSkel.Skeleton):
            skels.append(UsdSkel.Skeleton(prim))
    return skels


def _problem(px: dict[str, Any], skel: Any, query: Any) -> str | None:
    """Why this Skeleton cannot be read (a sentence naming prim paths), or None."""
    where = f"Skeleton <{skel.GetPath()}>"
    if not query:
        return f"{where} is invalid (UsdSkel could not build its joint topology)"
    anim = query.GetAnimQuery()
    shapes = list(anim.GetBlendShapeOrder()) if anim else []
    anim_where = f"SkelAnimation <{anim.GetPrim().GetPath()}>" if anim else ""
    only_shapes = f"; its {anim_where} animates blend shapes only ({', '.join(shapes)})" if shapes else ""
    if len(query.GetJointOrder()) == 0:
        return f"{where} has no joints{only_shapes}" if shapes else f"{where} has no joints"
    if not anim:
        prim = skel.GetPrim()
        if prim.HasRelationship("skel:animationSource") and not prim.HasAPI(px["UsdSkel"].BindingAPI):
            return (f"{where} authors skel:animationSource but does not apply SkelBindingAPI, so UsdSkel "
                    "ignores the binding (add apiSchemas = [\"SkelBindingAPI\"] to the Skeleton)")
        return f"{where} has no SkelAnimation bound through skel:animationSource"
    joints = set(query.GetJointOrder())
    if not any(j in joints for j in anim.GetJointOrder()):
        return f"{anim_where} drives none of the joints of {where}{only_shapes}"
    sk_anim = px["UsdSkel"].Animation(anim.GetPrim())
    attrs = (
        ("translations", sk_anim.GetTranslationsAttr()),
        ("rotations", sk_anim.GetRotationsAttr()),
        ("scales", sk_anim.GetScalesAttr()),
    )
    missing = [n for n, a in attrs if not a.HasValue()]
    if missing:
        return f"{anim_where} has no {' or '.join(missing)}; UsdSkel needs all three to compute joint transforms"
    return None


def _read_skeleton(
    px: dict[str, Any], stage: Any, path: str | os.PathLike[str], skel: Any, query: Any
) -> Clip | KeyframedClip:
    Usd = px["Usd"]
    anim = query.GetAnimQuery()
    joint_paths = [str(j) for j in query.GetJointOrder()]
    seen: set[str] = set()
    for j in joint_paths:  # UsdSkel builds a topology even from repeated or empty joint tokens
        if j in seen or not j:
            raise FormatError(f"Skeleton <{skel.GetPath()}>: joint {j!r} is listed twice" if j
                              else f"Skeleton <{skel.GetPath()}>: a joint path is empty", path)
        seen.add(j)
    parents = np.asarray(query.GetTopology().GetParentIndices(), np.int64)

    fps = float(stage.GetFramesPerSecond())
    tcps = float(stage.GetTimeCodesPerSecond())
    for name, rate in (("framesPerSecond", fps), ("timeCodesPerSecond", tcps)):
        if not RATE_RANGE[0] <= rate <= RATE_RANGE[1]:  # also False for NaN
            raise FormatError(
                f"the stage's {name} is {rate:g}; it must lie within {RATE_RANGE[0]:g}..{RATE_RANGE[1]:g}",
                path,
                _line_of_property(path, name),
            )
    samples = np.asarray(anim.GetJointTransformTimeSamples(), np.float64)
    if not np.all(np.isfinite(samples)):
        raise FormatError(f"SkelAnimation <{anim.GetPrim().GetPath()}> has a non-finite time sample", path)
    start, end = _stage_range(path, stage)
    times, keys, dense, outside = _timeline(samples, fps, tcps, start, end)
    if outside[0] or outside[1]:
        warnings.warn(f"{path}: SkelAnimation <{anim.GetPrim().GetPath()}>: "
                      + " and ".join(f"{n} time sample{'s' * (n != 1)} {side}" for n, side in (
                          (outside[0], f"before the stage's startTimeCode {start:g}"),
                          (outside[1], f"after its endTimeCode {end:g}")) if n)
                      + " not read: the clip covers the stage's time range", UserWarning, stacklevel=2)
    if dense and len(times) > MAX_RESAMPLED:
        raise FormatError(f"SkelAnimation <{anim.GetPrim().GetPath()}>: its off-grid time samples would resample to "
                          f"{len(times)} frames (at most {MAX_RESAMPLED})", path)
    # A 24 KB file with a last time sample at 1e12 claims a 10^12-frame timeline: refuse it before sampling.
    frames = len(times) if dense else int(keys[-1]) + 1
    too_large = timeline_too_large(frames, len(joint_paths))
    if too_large is not None:
        raise FormatError(f"SkelAnimation <{anim.GetPrim().GetPath()}>: {too_large}", path)

    # Per-time-code pxr calls are unavoidable; everything after them is vectorised.
    source = [str(a) for a in anim.GetJointOrder()]
    index = {p: i for i, p in enumerate(joint_paths)}
    mapped = np.array([index.get(p, -1) for p in source])
    keep = mapped >= 0
    N = len(times)
    t_anim = np.empty((N, len(source), 3))
    r_anim = np.empty((N, len(source), 4))
    s_anim = np.empty((N, len(source), 3))
    for i, t in enumerate(times):
        code = Usd.TimeCode.Default() if t is None else Usd.TimeCode(float(t))
        tr, ro, sc = anim.ComputeJointLocalTransformComponents(code)
        if not (len(tr) == len(ro) == len(sc) == len(source)):
            raise FormatError(
                f"SkelAnimation <{anim.GetPrim().GetPath()}> at time {code}: {len(tr)} translations, "
                f"{len(ro)} rotations, {len(sc)} scales for {len(source)} joints",
                path,
            )
        t_anim[i], r_anim[i], s_anim[i] = np.asarray(tr), np.asarray(ro), np.asarray(sc, np.float64)
    _check_pose_values(path, anim, source, times, t_anim, r_anim, s_anim)

    rest_t, rest_r, rest_s = _rest_pose(px, path, skel, query, parents, t_anim, r_anim, s_anim, mapped)
    translations = np.repeat(rest_t[None], N, axis=0)
    rotations = np.repeat(rest_r[None], N, axis=0)
    scales = np.repeat(rest_s[None], N, axis=0)
    translations[:, mapped[keep]] = t_anim[:, keep]
    rotations[:, mapped[keep]] = rot.normalize(r_anim[:, keep])  # authored quats need not be unit
    scales[:, mapped[keep]] = s_anim[:, keep]
    kept_scales = None if np.all(np.abs(scales - 1.0) <= 1e-7) else scales

    skeleton = Skeleton(
        _joint_names(skel, joint_paths),
        parents,
        rest_t,
        rest_r,
        is_end=_end_flags(skel, joint_paths),
    )
    up_axis = str(px["UsdGeom"].GetStageUpAxis(stage))
    up, up_source = up_axis.upper(), "file"
    if up not in ("Y", "Z"):
        # UsdGeom allows Y or Z only; Y is its fallback, as for a stage that authors none.
        warnings.warn(f"{path}: stage upAxis {up_axis!r} is not one USD allows (Y or Z); read as Y, USD's "
                      "fallback", UserWarning, stacklevel=2)
        up, up_source = "Y", "guess"
    metadata = {
        "unit": float(px["UsdGeom"].GetStageMetersPerUnit(stage)),
        # USD declares both (metersPerUnit falls back to its documented 0.01 when unauthored: still the file's).
        "unit:source": "file",
        "up_axis": up,
        "up_axis:source": up_source,
        "source": Path(path).name,
        "usd:upAxis": up_axis,  # as authored, kept for readers of older metadata
        "usd:metersPerUnitAuthored": bool(stage.HasAuthoredMetadata("metersPerUnit")),
        "usd:skeleton": str(skel.GetPath()),
        "usd:animation": str(anim.GetPrim().GetPath()),
        "usd:joints": tuple(joint_paths),
        "usd:timeCodesPerSecond": tcps,
        "usd:framesPerSecond": fps,
        # Frame 0's time code (the stage's startTimeCode when authored) and the last frame's.
        "usd:startTimeCode": None if times[0] is None else float(times[0]),
        "usd:endTimeCode": None if times[-1] is None else float(times[-1]),
        "usd:timeRangeAuthored": start is not None,
        "usd:resampled": dense,
    }
    method = anim.GetPrim().GetCustomDataByKey("mocapcompress:method")
    if method:  # written by this project's writer: the samples are a compression's keys
        metadata["compress:method"] = str(method)
    if dense:
        return Clip(skeleton, fps, rotations, translations, kept_scales, metadata)
    return KeyframedClip(
        skeleton, fps, int(keys[-1]) + 1, keys, rotations, translations, kept_scales, metadata=metadata
    )


def _check_pose_values(path: str | os.PathLike[str], anim: Any, source: list[str], times: list[float | None],
                       t: NDArray[np.float64], r: NDArray[np.float64], s: NDArray[np.float64]) -> None:
    """Non-finite values and zero-length quaternions are errors naming the joint and time code; other
    quaternions are normalised later (authored ones need not be unit)."""
    where = f"SkelAnimation <{anim.GetPrim().GetPath()}>"
    norms = np.linalg.norm(r, axis=-1)
    for what, bad in (("translation", ~np.all(np.isfinite(t), axis=-1)), ("rotation", ~np.all(np.isfinite(r), axis=-1)),
                      ("scale", ~np.all(np.isfinite(s), axis=-1)), ("zero-length rotation", norms < MIN_QUAT_NORM)):
        if np.any(bad):
            i, j = (int(v) for v in np.argwhere(bad)[0])
            kind = what if what.startswith("zero") else f"non-finite {what}"
            raise FormatError(f"{where}: {kind} of joint {source[j]!r} at time code {times[i]}", path)


def _stage_range(path: str | os.PathLike[str], stage: Any) -> tuple[float | None, float | None]:
    """The stage's authored ``startTimeCode`` and ``endTimeCode`` (None where not authored).

    An ``endTimeCode`` before the ``startTimeCode`` (an empty range, which players
    treat as no range) is ignored with a warning: the samples then say where the
    clip ends.
    """
    bounds: list[float | None] = []
    for name, value in (("startTimeCode", stage.GetStartTimeCode()), ("endTimeCode", stage.GetEndTimeCode())):
        if not stage.HasAuthoredMetadata(name):
            bounds.append(None)
            continue
        if not np.isfinite(value):
            raise FormatError(f"the stage's {name} is {value:g}; it must be finite", path,
                              _line_of_property(path, name))
        bounds.append(float(value))
    start, end = bounds
    if start is not None and end is not None and end < start:
        warnings.warn(f"{path}: the stage's endTimeCode {end:g} is before its startTimeCode {start:g}; "
                      "ignored (the clip ends at the last time sample)", UserWarning, stacklevel=3)
        end = None
    return start, end


def _timeline(
    samples: NDArray[np.float64], fps: float, tcps: float, start: float | None = None, end: float | None = None
) -> tuple[list[float | None], NDArray[np.int64], bool, tuple[int, int]]:
    """Times to evaluate, key frame indices, whether the result is a dense resampling, and how many
    samples lie before and after the stage's range (not read).

    Frame 0 is the stage's ``start`` time code, else the first time sample; a
    time code ``t`` is frame ``(t - t0) * fps / tcps``. The last frame is the
    last grid frame at or before ``end`` when that is authored, else the first
    grid frame at or after the last sample. Samples inside that range and on
    the grid become keys, with a key added at frame 0 and at the last frame
    when no sample is there (UsdSkel's value at that time: the held first or
    last sample, or the interpolation across a range boundary). Otherwise the
    animation is sampled at every grid frame.
    """
    if samples.size == 0:  # default values only: one pose
        return [None], np.zeros(1, np.int64), False, (0, 0)
    step = tcps / fps
    t0 = samples[0] if start is None else start
    pos = (samples - t0) / step
    last = pos[-1] if end is None else (end - t0) / step
    last = max(last, 0.0)  # samples all before an authored start, no end: one frame at the start
    if max(abs(pos[0]), abs(pos[-1]), last) > 2**53:  # beyond exact integers: no frame grid (refused by the caller)
        return [None] * (MAX_RESAMPLED + 1), np.arange(0), True, (0, 0)
    n_last = int(np.floor(last + GRID_TOLERANCE)) if end is not None else int(np.ceil(last - GRID_TOLERANCE))
    before = pos < -GRID_TOLERANCE
    after = pos > last + GRID_TOLERANCE
    inside = ~(before | after)
    outside = (int(np.count_nonzero(before)), int(np.count_nonzero(after)))
    p = pos[inside]
    keys = np.rint(p).astype(np.int64)
    if np.all(np.abs(p - keys) <= GRID_TOLERANCE) and np.all(np.diff(keys) > 0):
        times = list(samples[inside])
        if keys.size == 0 or keys[0] != 0:
            times.insert(0, t0)
            keys = np.concatenate([[0], keys])
        if keys[-1] != n_last:
            times.append(t0 + n_last * step)
            keys = np.concatenate([keys, [n_last]])
        return times, keys, False, outside
    if n_last + 1 > MAX_RESAMPLED:
        return [None] * (MAX_RESAMPLED + 1), np.arange(0), True, outside
    return list(t0 + np.arange(n_last + 1) * step), np.arange(n_last + 1), True, outside


def _rest_pose(
    px: dict[str, Any],
    path: str | os.PathLike[str],
    skel: Any,
    query: Any,
    parents: NDArray[np.int64],
    t_anim: NDArray[np.float64],
    r_anim: NDArray[np.float64],
    s_anim: NDArray[np.float64],
    mapped: NDArray[np.int64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Local rest translation, rotation, scale per joint, shapes (J, 3), (J, 4), (J, 3).

    From ``restTransforms`` when authored for every joint; else from
    ``bindTransforms`` (local = bind * inverse(parent bind)); else the first
    animated pose (identity for joints it does not drive).
    """
    J = len(parents)
    rest = _sized(skel.GetRestTransformsAttr().Get())
    bind = _sized(skel.GetBindTransformsAttr().Get())
    if rest is not None and len(rest) == J:
        local = np.asarray(query.ComputeJointLocalTransforms(px["Usd"].TimeCode.Default(), True), np.float64)
    elif bind is not None and len(bind) == J:
        world = np.asarray(bind, np.float64)
        local = world.copy()
        for j in range(J):
            if parents[j] >= 0:
                try:
                    local[j] = world[j] @ np.linalg.inv(world[parents[j]])
                except np.linalg.LinAlgError:
                    raise FormatError(f"Skeleton <{skel.GetPath()}>: the bindTransforms matrix of joint {parents[j]} "
                                      "is singular", path) from None
    else:
        keep = mapped >= 0
        t = np.zeros((J, 3))
        r = np.tile(rot.IDENTITY, (J, 1))
        s = np.ones((J, 3))
        at = mapped[keep]
        t[at], r[at], s[at] = t_anim[0, keep], rot.normalize(r_anim[0, keep]), s_anim[0, keep]
        return t, r, s
    if not np.all(np.isfinite(local)):
        raise FormatError(f"Skeleton <{skel.GetPath()}>: the rest or bind transforms hold non-finite values", path)
    try:
        t, r, s, shear = matrices_to_trs(local)
    except (np.linalg.LinAlgError, ValueError):  # scipy refuses a null or left-handed rotation part
        raise FormatError(f"Skeleton <{skel.GetPath()}>: a rest or bind transform is degenerate", path) from None
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(r)) and np.all(np.isfinite(s))):
        raise FormatError(f"Skeleton <{skel.GetPath()}>: a rest or bind transform is degenerate", path)
    if shear > SHEAR_TOLERANCE:
        raise UnsupportedFeatureError(
            f"Skeleton <{skel.GetPath()}>: a rest transform has shear ({shear:.3g}); "
            "only translate/rotate/scale is supported",
            path,
        )
    return t, r, s


def _joint_names(skel: Any, joint_paths: list[str]) -> tuple[str, ...]:
    """``jointNames`` when authored and unique, else the last path element, else the full joint path."""
    authored = skel.GetJointNamesAttr().Get()
    if (authored is not None and len(authored) == len(joint_paths) and len(set(authored)) == len(authored)
            and all(authored)):
        return tuple(str(n) for n in authored)
    leaves = [p.rsplit("/", 1)[-1] for p in joint_paths]
    if len(set(leaves)) == len(leaves):
        return tuple(leaves)
    counts: dict[str, int] = {}
    for n in leaves:
        counts[n] = counts.get(n, 0) + 1
    return tuple(leaf if counts[leaf] == 1 else p for leaf, p in zip(leaves, joint_paths, strict=True))


def _end_flags(skel: Any, joint_paths: list[str]) -> NDArray[np.bool_]:
    """End-site flags this project's writer keeps in the Skeleton's customData."""
    data = skel.GetPrim().GetCustomDataByKey("mocapcompress:endSites")
    ends = {str(p) for p in data} if data else set()
    return np.array([p in ends for p in joint_paths], bool)


def _sized(value: Any) -> Any:
    """An authored array value, or None when it is missing or not an array (a mistyped attribute)."""
    try:
        len(value)
    except TypeError:
        return None
    return value
