"""USD stage timing: frames count from the stage's startTimeCode, so every output stays in sync with the stage.

Stages here are authored with usd-core; UsdSkel's own evaluation at each time code is the reference.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pxr", reason="usd-core is an optional dependency (mocapcompress[usd])")

from pxr import Gf, Usd, UsdSkel, Vt  # noqa: E402

import mocapcompress as mc  # noqa: E402
from mocapcompress import kinematics  # noqa: E402
from mocapcompress_usd._check import usdskel_positions  # noqa: E402


def _stage(path: Path, samples: list[float], start: float | None = 0.0, end: float | None = None,
           tcps: float = 24.0, fps: float = 24.0) -> Path:
    """A two-joint arm whose hand offset and shoulder turn change at every time sample.

    The sample at time code ``t`` has the root at ``(t, 0, 0)`` and the shoulder turned ``10 t`` degrees about Z.
    ``start``/``end`` None leave that stage metadata unauthored.
    """
    st = Usd.Stage.CreateNew(str(path))
    st.SetTimeCodesPerSecond(tcps)
    st.SetFramesPerSecond(fps)
    if start is not None:
        st.SetStartTimeCode(start)
    if end is not None:
        st.SetEndTimeCode(end)
    root = UsdSkel.Root.Define(st, "/Arm")
    skel = UsdSkel.Skeleton.Define(st, "/Arm/Skel")
    anim = UsdSkel.Animation.Define(st, "/Arm/Skel/Anim")
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])
    joints = Vt.TokenArray(["Shoulder", "Shoulder/Hand"])
    skel.CreateJointsAttr(joints)
    rest = [Gf.Matrix4d(1), Gf.Matrix4d(1).SetTranslate(Gf.Vec3d(0, 2, 0))]
    skel.CreateRestTransformsAttr(Vt.Matrix4dArray(rest))
    skel.CreateBindTransformsAttr(Vt.Matrix4dArray([rest[0], rest[1]]))
    anim.CreateJointsAttr(joints)
    t_attr, r_attr, s_attr = anim.CreateTranslationsAttr(), anim.CreateRotationsAttr(), anim.CreateScalesAttr()
    s_attr.Set(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)] * 2))
    for t in samples:
        half = np.radians(10.0 * t) / 2
        t_attr.Set(Vt.Vec3fArray([Gf.Vec3f(t, 0, 0), Gf.Vec3f(0, 2, 0)]), Usd.TimeCode(t))
        r_attr.Set(Vt.QuatfArray([Gf.Quatf(float(np.cos(half)), 0, 0, float(np.sin(half))), Gf.Quatf(1)]),
                   Usd.TimeCode(t))
    st.SetDefaultPrim(root.GetPrim())
    st.GetRootLayer().Save()
    return path


def _assert_frames_are_time_codes(path: Path, clip: mc.Clip | mc.KeyframedClip, codes: list[float | None]) -> None:
    """Frame ``k`` of ``clip`` has UsdSkel's joint positions at time code ``codes[k]``."""
    assert clip.num_frames == len(codes)
    dense = clip.sample() if isinstance(clip, mc.KeyframedClip) else clip
    ours = kinematics.world_positions(dense)
    ref = usdskel_positions(path, "/Arm/Skel", codes)
    np.testing.assert_allclose(ours, ref, atol=1e-5)


def test_frame_zero_is_the_stage_start_holding_the_first_sample(tmp_path: Path) -> None:
    path = _stage(tmp_path / "late.usda", [1, 2, 4], start=0, end=4)
    clip = mc.read(path)
    assert isinstance(clip, mc.KeyframedClip)
    assert clip.num_frames == 5 and clip.keys.tolist() == [0, 1, 2, 4]
    # Frame 0 is time code 0 and holds the first sample (time code 1): root at x=1, not x=0.
    np.testing.assert_allclose(clip.translations[0, 0], [1, 0, 0], atol=1e-6)
    np.testing.assert_allclose(clip.sample().translations[:, 0, 0], [1, 1, 2, 3, 4], atol=1e-6)
    _assert_frames_are_time_codes(path, clip, [0, 1, 2, 3, 4])
    assert clip.metadata["usd:startTimeCode"] == 0.0 and clip.metadata["usd:endTimeCode"] == 4.0
    assert clip.metadata["usd:timeRangeAuthored"] is True


def test_an_end_past_the_last_sample_holds_the_last_value(tmp_path: Path) -> None:
    path = _stage(tmp_path / "short.usda", [1, 3], start=0, end=6)
    clip = mc.read(path)
    assert isinstance(clip, mc.KeyframedClip) and clip.keys.tolist() == [0, 1, 3, 6]
    _assert_frames_are_time_codes(path, clip, [0, 1, 2, 3, 4, 5, 6])
    np.testing.assert_allclose(clip.sample().translations[4:, 0, 0], [3, 3, 3], atol=1e-6)


def test_samples_outside_the_stage_range_are_not_read_and_say_so(tmp_path: Path) -> None:
    path = _stage(tmp_path / "wide.usda", [0, 1, 2, 3, 4, 5, 6], start=2, end=4)
    with pytest.warns(UserWarning, match=r"2 time samples before the stage's startTimeCode 2 and "
                                         r"2 time samples after its endTimeCode 4 not read"):
        clip = mc.read(path)
    assert clip.num_frames == 3 and clip.metadata["usd:startTimeCode"] == 2.0
    _assert_frames_are_time_codes(path, clip, [2, 3, 4])


def test_a_range_boundary_between_samples_is_usdskels_interpolation(tmp_path: Path) -> None:
    path = _stage(tmp_path / "between.usda", [0, 4, 8], start=2, end=6)
    with pytest.warns(UserWarning, match="1 time sample before .* and 1 time sample after"):
        clip = mc.read(path)
    assert isinstance(clip, mc.KeyframedClip) and clip.keys.tolist() == [0, 2, 4]
    np.testing.assert_allclose(clip.translations[:, 0, 0], [2, 4, 6], atol=1e-6)
    _assert_frames_are_time_codes(path, clip, [2, 3, 4, 5, 6])


def test_no_authored_range_starts_at_the_first_sample(tmp_path: Path) -> None:
    path = _stage(tmp_path / "free.usda", [3, 5, 7], start=None, end=None)
    clip = mc.read(path)
    assert isinstance(clip, mc.KeyframedClip) and clip.keys.tolist() == [0, 2, 4]
    assert clip.metadata["usd:startTimeCode"] == 3.0 and clip.metadata["usd:timeRangeAuthored"] is False
    _assert_frames_are_time_codes(path, clip, [3, 4, 5, 6, 7])


def test_only_a_start_authored_ends_at_the_last_sample(tmp_path: Path) -> None:
    path = _stage(tmp_path / "open.usda", [2, 3], start=0, end=None)
    clip = mc.read(path)
    assert clip.num_frames == 4
    _assert_frames_are_time_codes(path, clip, [0, 1, 2, 3])


def test_off_grid_samples_resample_from_the_stage_start(tmp_path: Path) -> None:
    path = _stage(tmp_path / "offgrid.usda", [1.5, 2.5], start=0, end=3)
    clip = mc.read(path)
    assert isinstance(clip, mc.Clip) and clip.metadata["usd:resampled"] is True
    _assert_frames_are_time_codes(path, clip, [0, 1, 2, 3])


def test_time_codes_per_second_differ_from_frames_per_second(tmp_path: Path) -> None:
    # 48 time codes a second played at 24 fps: a frame every 2 time codes, counted from the start (1).
    path = _stage(tmp_path / "tc48.usda", [3, 5, 9], start=1, end=9, tcps=48.0)
    clip = mc.read(path)
    assert isinstance(clip, mc.KeyframedClip) and clip.fps == 24.0 and clip.keys.tolist() == [0, 1, 2, 4]
    _assert_frames_are_time_codes(path, clip, [1, 3, 5, 7, 9])


def test_an_end_before_the_start_is_ignored_with_a_warning(tmp_path: Path) -> None:
    path = _stage(tmp_path / "backwards.usda", [1, 2], start=0, end=-5)
    with pytest.warns(UserWarning, match=r"endTimeCode -5 is before its startTimeCode 0; ignored"):
        clip = mc.read(path)
    _assert_frames_are_time_codes(path, clip, [0, 1, 2])


def test_usd_to_usd_and_through_bvh_keep_frame_zero_at_the_stage_start(tmp_path: Path) -> None:
    path = _stage(tmp_path / "late.usda", [1, 2, 3, 4, 5, 6], start=0, end=6)
    direct = tmp_path / "direct.usda"
    mc.convert(path, direct)
    bvh = tmp_path / "via.bvh"
    mc.convert(path, bvh)
    via = tmp_path / "via.usda"
    mc.convert(bvh, via)
    read = mc.read(path)
    assert isinstance(read, mc.KeyframedClip)
    source = read.sample()
    for out in (direct, bvh, via):
        back = mc.read(out)
        back = back.sample() if isinstance(back, mc.KeyframedClip) else back
        assert back.num_frames == source.num_frames == 7, out.name
        # Root x per frame: 1 (held), 1, 2, ..., 6; one frame early would read 1, 2, ..., 6, 6.
        np.testing.assert_allclose(kinematics.world_positions(back)[:, 0, 0],
                                   kinematics.world_positions(source)[:, 0, 0], atol=1e-4, err_msg=out.name)


def _manifest_ranges(shared_data: Path) -> dict[str, tuple[float, float]]:
    """``range=A..B`` of each shared USD file, from MANIFEST.tsv (the stage's authored start and end)."""
    with open(shared_data / "MANIFEST.tsv", newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh, delimiter="\t"))
    out = {}
    for row in rows:
        if row[0].startswith("usd/"):
            field = next(f for f in row if "range=" in f)
            a, b = field.split("range=")[1].split()[0].split("..")
            out[row[0][4:]] = (float(a), float(b))
    return out


@pytest.mark.realdata
@pytest.mark.parametrize("name", ["CesiumMan.usdz", "RiggedSimple.usdz", "RiggedFigure.usdz",
                                  "openusd_bakeSkinning_lbs.usda", "openusd_imagingGL_skeleton.usda",
                                  "openusd_usdview_arm.usda", "assimp_simple-skin-animation-test.usda"])
def test_shared_files_span_their_stage_range(shared_data: Path, name: str) -> None:
    path = shared_data / "usd" / name
    start, end = _manifest_ranges(shared_data)[name]
    clip = mc.read(path)
    meta = clip.metadata
    assert meta["usd:startTimeCode"] == start and meta["usd:endTimeCode"] == end
    assert meta["usd:timeRangeAuthored"] is True
    step = meta["usd:timeCodesPerSecond"] / meta["usd:framesPerSecond"]
    assert clip.num_frames == round((end - start) / step) + 1
    dense = clip.sample() if isinstance(clip, mc.KeyframedClip) else clip
    ref = usdskel_positions(path, meta["usd:skeleton"], [start, end])
    np.testing.assert_allclose(kinematics.world_positions(dense)[[0, -1]], ref,
                               atol=1e-5 * kinematics.body_height(dense))


def test_usd_to_usd_keeps_the_stage_start_and_a_trim_moves_it(tmp_path: Path) -> None:
    # Samples 5..12 on a stage from 5: the output stage starts at 5 too, its samples at the same time codes.
    path = _stage(tmp_path / "late.usda", [5, 6, 7, 8, 9, 10, 11, 12], start=5, end=12)
    out = tmp_path / "out.usda"
    mc.convert(path, out, method="none")
    st = Usd.Stage.Open(str(out))
    assert (st.GetStartTimeCode(), st.GetEndTimeCode()) == (5.0, 12.0)
    anim = UsdSkel.Animation(st.GetPrimAtPath(f"{st.GetDefaultPrim().GetPath()}/Skeleton/Animation"))
    assert anim.GetTranslationsAttr().GetTimeSamples() == [5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 12.0]
    assert anim.GetTranslationsAttr().Get(Usd.TimeCode(9))[0][0] == pytest.approx(9.0)
    # --frames 2:5 keeps source frames 2..5, which are time codes 7..10 of the source stage.
    cut = tmp_path / "cut.usda"
    mc.convert(path, cut, method="none", frames=(2, 5))
    st = Usd.Stage.Open(str(cut))
    assert (st.GetStartTimeCode(), st.GetEndTimeCode()) == (7.0, 10.0)
    anim = UsdSkel.Animation(st.GetPrimAtPath(f"{st.GetDefaultPrim().GetPath()}/Skeleton/Animation"))
    assert anim.GetTranslationsAttr().Get(Usd.TimeCode(7))[0][0] == pytest.approx(7.0)


def test_a_clip_from_elsewhere_starts_at_time_code_zero(tmp_path: Path) -> None:
    from mocapcompress.testing import make_clip

    out = tmp_path / "synthetic.usda"
    mc.write(out, make_clip(frames=12))
    assert Usd.Stage.Open(str(out)).GetStartTimeCode() == 0.0
