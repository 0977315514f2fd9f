"""USD writer: UsdSkel's own playback of the written file is KeyframedClip.sample(); validators report no errors."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pxr", reason="usd-core is an optional dependency (mocapcompress[usd])")

import mocapcompress as mc
from mocapcompress import kinematics
from mocapcompress import rotations as rot
from mocapcompress.atomic import OutputStage
from mocapcompress.errors import OptionError
from mocapcompress.model import Skeleton
from mocapcompress.testing import make_clip, make_skeleton
from mocapcompress_usd import _sniff
from mocapcompress_usd._check import usdskel_positions, validation_errors
from mocapcompress_usd._write import write_usd

EXTS = (".usda", ".usdc", ".usdz")


def _sparse(clip: mc.Clip, every: int = 25) -> mc.KeyframedClip:
    keys = np.unique(np.r_[np.arange(0, clip.num_frames, every), clip.num_frames - 1])
    return clip.keyframed(keys)


def _assert_usdskel_plays_sample(path: Path, kclip: mc.KeyframedClip, skeleton: str) -> None:
    """UsdSkel's joint positions at every original frame equal KeyframedClip.sample()'s FK, 1e-5 of height."""
    expected = kinematics.world_positions(kclip.sample())
    got = usdskel_positions(path, skeleton, [float(f) for f in range(kclip.num_frames)])
    height = kinematics.body_height(kclip.sample())
    err = np.abs(got - expected).max()
    assert err <= 1e-5 * height, f"max error {err:.3g} = {err / height:.3g} of height"


def _stage(path: Path):
    from pxr import Usd

    return Usd.Stage.Open(str(path))


def _rotated_rest_skeleton() -> Skeleton:
    base = make_skeleton()
    rest = rot.from_euler(np.linspace([5, -20, 30], [40, 15, -60], base.num_joints), "ZYX")
    return Skeleton(base.names, base.parents, base.offsets, rest, base.is_end)


@pytest.mark.parametrize("ext", EXTS)
@pytest.mark.parametrize("mesh", [True, False])
def test_usdskel_playback_equals_sample(tmp_path: Path, ext: str, mesh: bool) -> None:
    kclip = _sparse(make_clip(frames=90, fps=30.0, seed=3))
    path = tmp_path / f"walk{ext}"
    mc.write(path, kclip, mesh=mesh)
    _assert_usdskel_plays_sample(path, kclip, "/walk/Skeleton")
    assert _stage(path).GetPrimAtPath("/walk/Figure").IsValid() is mesh


@pytest.mark.parametrize("ext", EXTS)
def test_only_key_time_samples_are_written(tmp_path: Path, ext: str) -> None:
    kclip = _sparse(make_clip(frames=101))
    path = tmp_path / f"clip{ext}"
    mc.write(path, kclip)
    from pxr import UsdSkel

    st = _stage(path)
    anim = UsdSkel.Animation(st.GetPrimAtPath("/clip/Skeleton/Animation"))
    keys = [float(k) for k in kclip.keys]
    assert anim.GetTranslationsAttr().GetTimeSamples() == keys
    assert anim.GetRotationsAttr().GetTimeSamples() == keys
    # No scales in the clip: one default value, no samples.
    assert anim.GetScalesAttr().GetTimeSamples() == []
    assert anim.GetScalesAttr().Get() is not None


@pytest.mark.parametrize("ext", EXTS)
def test_stage_metadata(tmp_path: Path, ext: str) -> None:
    kclip = _sparse(make_clip(frames=40, fps=120.0))
    path = tmp_path / f"meta{ext}"
    mc.write(path, kclip)
    from pxr import UsdGeom

    st = _stage(path)
    assert st.GetDefaultPrim().GetPath() == "/meta"
    assert st.HasAuthoredMetadata("upAxis") and UsdGeom.GetStageUpAxis(st) == "Y"
    assert st.HasAuthoredMetadata("metersPerUnit") and UsdGeom.GetStageMetersPerUnit(st) == 0.01  # make_clip: cm
    assert st.GetTimeCodesPerSecond() == st.GetFramesPerSecond() == 120.0
    assert (st.GetStartTimeCode(), st.GetEndTimeCode()) == (0.0, 39.0)


@pytest.mark.parametrize("ext", EXTS)
@pytest.mark.parametrize("variant", ["plain", "no-mesh", "scales", "rest-rotations", "z-up"])
def test_usd_validators_report_no_errors(tmp_path: Path, ext: str, variant: str) -> None:
    clip = make_clip(frames=30, skeleton=_rotated_rest_skeleton() if variant == "rest-rotations" else None)
    options = {"mesh": variant != "no-mesh", "up_axis": "Z" if variant == "z-up" else ""}
    if variant == "scales":
        clip = mc.Clip(clip.skeleton, clip.fps, clip.rotations, clip.translations, np.full(clip.translations.shape, 1.5))
    path = tmp_path / f"valid{ext}"
    mc.write(path, _sparse(clip, 10), **options)
    assert validation_errors(path) == []


def test_validators_do_catch_errors(tmp_path: Path) -> None:
    # The check itself can fail: a stage without defaultPrim and metersPerUnit is reported.
    bare = tmp_path / "bare.usda"
    bare.write_text('#usda 1.0\ndef Xform "A"\n{\n}\n')
    names = " ".join(validation_errors(bare))
    assert "MissingDefaultPrim" in names and "MissingMetersPerUnitMetadata" in names


def test_joint_paths_names_and_transforms(tmp_path: Path) -> None:
    sk = _rotated_rest_skeleton()
    kclip = _sparse(make_clip(frames=30, skeleton=sk), 10)
    path = tmp_path / "rest.usda"
    mc.write(path, kclip)
    from pxr import UsdSkel

    st = _stage(path)
    skel = UsdSkel.Skeleton(st.GetPrimAtPath("/rest/Skeleton"))
    joints = list(skel.GetJointsAttr().Get())
    assert joints[:3] == ["root", "root/b0_j0", "root/b0_j0/b0_j1"]
    assert list(skel.GetJointNamesAttr().Get()) == list(sk.names)
    rest = np.asarray(skel.GetRestTransformsAttr().Get())
    bind = np.asarray(skel.GetBindTransformsAttr().Get())
    # restTransforms are local: translation = offset; bindTransforms are the FK rest pose.
    np.testing.assert_allclose(rest[:, 3, :3], sk.offsets, atol=1e-12)
    rest_clip = mc.Clip(sk, 30.0, sk.rest_rotations[None], sk.offsets[None])
    world_rot, world_pos = kinematics.world_transforms(rest_clip)
    np.testing.assert_allclose(bind[:, 3, :3], world_pos[0], atol=1e-12)
    np.testing.assert_allclose(np.swapaxes(bind[:, :3, :3], 1, 2), rot.to_matrix(world_rot[0]), atol=1e-12)
    back = mc.read(path)
    np.testing.assert_allclose(np.abs(np.sum(back.skeleton.rest_rotations * sk.rest_rotations, axis=1)), 1.0, atol=1e-12)
    np.testing.assert_array_equal(back.skeleton.is_end, sk.is_end)  # end sites stay joints, flag kept
    _assert_usdskel_plays_sample(path, kclip, "/rest/Skeleton")


def test_names_that_are_not_identifiers(tmp_path: Path) -> None:
    base = make_skeleton(chain=1, branches=1)
    sk = Skeleton(["mixamorig:Hips", "mixamorig:Spine 1", "end site"], base.parents, base.offsets, is_end=base.is_end)
    kclip = _sparse(make_clip(frames=20, skeleton=sk), 5)
    path = tmp_path / "names.usdc"
    mc.write(path, kclip)
    from pxr import UsdSkel

    st = _stage(path)
    skel = UsdSkel.Skeleton(st.GetPrimAtPath("/names/Skeleton"))
    assert list(skel.GetJointsAttr().Get()) == [
        "mixamorig_Hips",
        "mixamorig_Hips/mixamorig_Spine_1",
        "mixamorig_Hips/mixamorig_Spine_1/end_site",
    ]
    assert mc.read(path).skeleton.names == sk.names
    assert validation_errors(path) == []


def test_scales_round_trip_through_half3(tmp_path: Path) -> None:
    clip = make_clip(frames=30)
    scales = 1.0 + 0.25 * np.round(np.sin(np.arange(30))[:, None, None] * 2) * np.ones((1, clip.num_joints, 3))
    clip = mc.Clip(clip.skeleton, clip.fps, clip.rotations, clip.translations, scales)  # half-exact values
    kclip = _sparse(clip, 7)
    path = tmp_path / "scaled.usda"
    mc.write(path, kclip)
    # At the keys UsdSkel plays the clip exactly.
    keys = [float(k) for k in kclip.keys]
    got = usdskel_positions(path, "/scaled/Skeleton", keys)
    expected = kinematics.world_positions(kclip.sample(kclip.keys))
    assert np.abs(got - expected).max() <= 1e-5 * kinematics.body_height(kclip.sample())
    # Between keys UsdSkel interpolates half3 scales in half precision: within one half ulp-step (2^-10 relative).
    from pxr import UsdSkel

    st = _stage(path)
    scales_attr = UsdSkel.Animation(st.GetPrimAtPath("/scaled/Skeleton/Animation")).GetScalesAttr()
    usd_scales = np.array([np.asarray(scales_attr.Get(float(f)), np.float64) for f in range(30)])
    ours = kclip.sample().scales
    assert np.all(np.abs(usd_scales - ours) <= 2.0**-10 * np.abs(ours))
    assert np.abs(usd_scales - ours).max() > 0  # the rounding is real: documented, not hidden
    back = mc.read(path)
    np.testing.assert_allclose(back.scales, kclip.scales)


def test_up_axis_and_unit_options(tmp_path: Path) -> None:
    from pxr import UsdGeom

    kclip = _sparse(make_clip(frames=20), 5)
    path = tmp_path / "opts.usda"
    mc.write(path, kclip, up_axis="z", meters_per_unit=1.0)
    st = _stage(path)
    assert UsdGeom.GetStageUpAxis(st) == "Z" and UsdGeom.GetStageMetersPerUnit(st) == 1.0
    back = mc.read(path)
    assert back.metadata["usd:upAxis"] == "Z" and back.metadata["unit"] == 1.0
    # The read clip remembers its up axis, so writing it again keeps it.
    again = tmp_path / "again.usda"
    mc.write(again, back)
    assert UsdGeom.GetStageUpAxis(_stage(again)) == "Z"
    with pytest.raises(OptionError, match="up_axis='X' must be Y or Z"):
        mc.write(tmp_path / "bad.usda", kclip, up_axis="X")
    assert not (tmp_path / "bad.usda").exists()


def test_usdz_is_a_proper_package(tmp_path: Path) -> None:
    path = tmp_path / "pack.usdz"
    mc.write(path, _sparse(make_clip(frames=20), 5))
    with zipfile.ZipFile(path) as z:
        infos = z.infolist()
    assert [i.filename for i in infos] == ["pack.usdc"]
    assert all(i.compress_type == zipfile.ZIP_STORED for i in infos)
    with open(path, "rb") as f:  # usdz: every file's data starts on a 64-byte boundary
        for info in infos:
            f.seek(info.header_offset + 26)
            name_len, extra_len = np.frombuffer(f.read(4), "<u2")
            assert (info.header_offset + 30 + name_len + extra_len) % 64 == 0


@pytest.mark.parametrize("ext", EXTS)
def test_writes_only_to_staged_paths(tmp_path: Path, ext: str) -> None:
    final = tmp_path / f"staged{ext}"
    calls: list[Path] = []
    with OutputStage() as stage:

        def spy(p: os.PathLike[str]) -> Path:
            calls.append(Path(p))
            return stage(p)

        write_usd(final, _sparse(make_clip(frames=20), 5), stage=spy)
        present = sorted(p.name for p in tmp_path.iterdir())
        staged = stage(final)
        assert present == [staged.name] and staged.name.endswith(f".part{ext}") and staged.stat().st_size > 0
    assert calls == [final]
    assert sorted(p.name for p in tmp_path.iterdir()) == [final.name]


def test_a_failed_write_leaves_no_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import mocapcompress_usd._write as w

    def broken(*args, **kwargs):
        raise mc.MocapError("simulated failure")

    (tmp_path / "keep.usda").write_text("old")
    monkeypatch.setattr(w, "_add_figure", broken)
    with pytest.raises(mc.MocapError, match="simulated failure"):
        mc.write(tmp_path / "keep.usda", _sparse(make_clip(frames=20), 5))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.usda"]
    assert (tmp_path / "keep.usda").read_text() == "old"


def test_sniff() -> None:
    assert _sniff(b"#usda 1.0\n(\n")
    assert _sniff(b"PXR-USDC\x00\x00")
    assert not _sniff(b"HIERARCHY\nROOT Hips\n")
    assert not _sniff(b"PK\x03\x04" + bytes(22) + b"\x0a\x00\x00\x00" + b"model.gltf")


def test_sniff_real_usdz(tmp_path: Path) -> None:
    path = tmp_path / "s.usdz"
    mc.write(path, _sparse(make_clip(frames=10), 5))
    assert _sniff(path.read_bytes()[:4096])


def test_plugin_import_does_not_load_pxr_and_missing_pxr_is_reported(tmp_path: Path) -> None:
    code = f"""
import sys
import mocapcompress_usd, mocapcompress
from mocapcompress.host.registry import get_registry
get_registry()
assert "pxr" not in sys.modules, "pxr imported at plugin import"
sys.modules["pxr"] = None  # as if usd-core were not installed
try:
    mocapcompress.read({str(Path(__file__).parents[1] / "fixtures" / "usd_two_skeletons.usda")!r})
except mocapcompress.MissingDependencyError as e:
    print(e)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "USD input/output needs the 'usd-core' package: pip install 'mocapcompress[usd]'"


@pytest.mark.parametrize("ext", EXTS)
def test_rewriting_a_path_reads_the_new_content(tmp_path: Path, ext: str) -> None:
    # usd-core caches layers by path; a replaced file must not be served from a stale layer.
    path = tmp_path / f"again{ext}"
    mc.write(path, make_clip(frames=30).keyframed([0, 10, 29]))
    assert mc.read(path).num_frames == 30
    mc.write(path, make_clip(frames=50, seed=4).keyframed([0, 20, 49]))
    assert mc.read(path).keys.tolist() == [0, 20, 49]
