"""The one unit decision: the standing-height guess, ``unit=`` options, and a cm tolerance on a BVH."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from mocapcompress import conversion, kinematics
from mocapcompress import rotations as rot
from mocapcompress.cli import main
from mocapcompress.errors import OptionError
from mocapcompress.model import Clip, Skeleton
from mocapcompress.orientation import reference_joints, reorient
from mocapcompress.units import COMMON_UNITS, guess_unit, parse_unit, settle_unit, standing_height

# name, parent, offset (cm, Y up, facing +Z, left = +X): a T-posed figure 170 cm tall, toe tips to head top.
_BONES = [
    ("Hips", None, (0, 0, 0)),
    ("LeftUpLeg", "Hips", (9, -5, 0)), ("LeftLeg", "LeftUpLeg", (0, -42, 0)), ("LeftFoot", "LeftLeg", (0, -41, 0)),
    ("LeftToe", "LeftFoot", (0, -5, 12)), ("LeftToe_end", "LeftToe", (0, -2, 6)),
    ("RightUpLeg", "Hips", (-9, -5, 0)), ("RightLeg", "RightUpLeg", (0, -42, 0)),
    ("RightFoot", "RightLeg", (0, -41, 0)),
    ("RightToe", "RightFoot", (0, -5, 12)), ("RightToe_end", "RightToe", (0, -2, 6)),
    ("Spine", "Hips", (0, 12, 0)), ("Chest", "Spine", (0, 20, 0)), ("Neck", "Chest", (0, 20, 0)),
    ("Head", "Neck", (0, 10, 2)), ("Head_end", "Head", (0, 13, 0)),
    ("LeftArm", "Chest", (17, 16, 0)), ("LeftForeArm", "LeftArm", (28, 0, 0)), ("LeftHand", "LeftForeArm", (26, 0, 0)),
    ("LeftHand_end", "LeftHand", (17, 0, 0)),
    ("RightArm", "Chest", (-17, 16, 0)), ("RightForeArm", "RightArm", (-28, 0, 0)),
    ("RightHand", "RightForeArm", (-26, 0, 0)), ("RightHand_end", "RightHand", (-17, 0, 0)),
]
HEIGHT_CM = 170.0  # toe tips at -95, head top at +75


def figure_skeleton(reference: tuple[float, float, float] | None = None) -> Skeleton:
    """The T-posed figure; with ``reference``, under a floor-level root whose child the hips are, at that offset."""
    names = [n for n, _, _ in _BONES]
    parents = [-1 if p is None else names.index(p) for _, p, _ in _BONES]
    offsets = [list(o) for _, _, o in _BONES]
    offsets[0] = [0.0, 95.0, 0.0]  # hips above the floor
    is_end = [n.endswith("_end") for n in names]
    if reference is not None:
        names = ["Reference", *names]
        parents = [-1, *(p + 1 for p in parents)]
        offsets = [[0.0, 0.0, 0.0], [reference[0], reference[1], reference[2]], *offsets[1:]]
        is_end = [False, *is_end]
    return Skeleton(tuple(names), np.array(parents), np.array(offsets, float), is_end=np.array(is_end))


def figure_clip(frames: int = 40, reference: tuple[float, float, float] | None = None, *, arms_up: bool = False,
                crouch: float = 0.0, unit: float | None = None) -> Clip:
    """A walk-ish clip of the figure: hips move forward; optionally arms raised overhead or knees bent."""
    sk = figure_skeleton(reference)
    F, J = frames, sk.num_joints
    rotations = np.tile(rot.IDENTITY, (F, J, 1))
    translations = np.tile(sk.offsets, (F, 1, 1))
    hips = sk.names.index("Hips")
    translations[:, hips, 2] += np.linspace(0, 300, F)  # walks 3 m along +Z
    if arms_up:  # both arms straight up: hands 60 cm above the head top
        for side, sign in (("Left", 1.0), ("Right", -1.0)):
            rotations[:, sk.names.index(f"{side}Arm")] = rot.from_euler([[0, 0, sign * 90.0]], "XYZ")
    if crouch:
        for side in ("Left", "Right"):
            rotations[:, sk.names.index(f"{side}UpLeg")] = rot.from_euler([[-crouch, 0, 0]], "XYZ")
            rotations[:, sk.names.index(f"{side}Leg")] = rot.from_euler([[2 * crouch, 0, 0]], "XYZ")
    meta = {} if unit is None else {"unit": unit}
    return Clip(sk, 30.0, rotations, translations, metadata=meta)


def test_standing_height_is_feet_to_head_along_the_up_axis() -> None:
    h, how = standing_height(figure_clip())
    assert h == pytest.approx(HEIGHT_CM)
    assert "rest pose, feet to head" in how
    scale, how = guess_unit(figure_clip())
    assert scale == COMMON_UNITS["cm"] and "taken as cm (1.7 m)" in how


def test_raised_arms_and_crouching_do_not_change_the_standing_height() -> None:
    # Extent-based guesses call these 2.1 m and 1.3 m figures: the rest pose is what the figure stands as.
    up = kinematics.world_positions(figure_clip(arms_up=True))[:, :, 1]
    assert np.ptp(up, axis=1).min() > 1.2 * HEIGHT_CM
    assert standing_height(figure_clip(arms_up=True))[0] == pytest.approx(HEIGHT_CM)
    assert standing_height(figure_clip(crouch=50.0))[0] == pytest.approx(HEIGHT_CM)


def test_a_floor_reference_root_far_from_the_hips_is_no_part_of_the_figure() -> None:
    # Bandai files: the root lies on the floor at the origin, the hips start 3.8 m away.
    clip = figure_clip(reference=(380.0, 95.0, 0.0))
    assert reference_joints(clip.skeleton).tolist() == [True] + [False] * (clip.num_joints - 1)
    first = kinematics.world_positions(clip)[0]
    extent = float(np.max(first.max(axis=0) - first.min(axis=0)))
    assert extent > 2.0 * HEIGHT_CM  # the old guess's measure: a 4.7 m "figure" squeezed into 1.7 m
    scale, how = guess_unit(clip)
    assert scale == COMMON_UNITS["cm"], how


def test_the_height_is_measured_along_the_clips_up_axis() -> None:
    z_up = reorient(figure_clip().with_metadata(up_axis="Y"), "Z")
    assert z_up.metadata["up_axis"] == "Z"
    assert standing_height(z_up)[0] == pytest.approx(HEIGHT_CM)
    assert guess_unit(z_up)[0] == COMMON_UNITS["cm"]


def test_chains_fall_back_to_their_height_over_sampled_poses() -> None:
    sk = Skeleton(("a", "b", "c"), np.array([-1, 0, 1]), np.array([[0, 0, 0], [0, 2.0, 0], [0, 3.0, 0]]))
    clip = Clip(sk, 30.0, np.tile(rot.IDENTITY, (5, 3, 1)), np.tile(sk.offsets, (5, 1, 1)))
    h, how = standing_height(clip)
    assert h == pytest.approx(5.0) and "median height along Y over 5 poses" in how
    scale, how = guess_unit(clip)
    assert scale == pytest.approx(1.7 / 5.0) and "scaled to 1.7 m" in how


def test_a_long_clip_costs_what_a_short_one_does() -> None:
    import time

    short, long = figure_clip(frames=40), figure_clip(frames=100_000)
    t0 = time.perf_counter()
    guess_unit(short)
    t1 = time.perf_counter()
    guess_unit(long)
    t2 = time.perf_counter()
    assert t2 - t1 < 5 * (t1 - t0) + 0.05  # forward kinematics on a sample of poses only


@pytest.mark.parametrize(("text", "metres"), [("cm", 0.01), ("mm", 0.001), ("m", 1.0), ("inch", 0.0254),
                                              ("in", 0.0254), (" CM ", 0.01), ("0.0254", 0.0254), ("2", 2.0)])
def test_parse_unit_forms(text: str, metres: float) -> None:
    assert parse_unit(text, "reader 'bvh': option unit") == metres


@pytest.mark.parametrize("text", ["furlong", "0", "-1", "nan", "inf", ""])
def test_parse_unit_refuses_with_one_line(text: str) -> None:
    with pytest.raises(OptionError) as info:
        parse_unit(text, "reader 'bvh': option unit")
    message = str(info.value)
    assert "\n" not in message
    assert message == (f"reader 'bvh': option unit={text!r} must be cm, mm, m, inch or a positive number "
                       f"of metres per unit")


def test_settle_unit_keeps_a_declared_unit_and_marks_a_guess() -> None:
    declared = settle_unit(figure_clip(unit=0.0254).with_metadata(**{"unit:source": "user"}))
    assert declared.metadata["unit"] == 0.0254 and declared.metadata["unit:source"] == "user"
    stored = settle_unit(figure_clip(unit=0.01))
    assert stored.metadata["unit:source"] == "file"
    guessed = settle_unit(figure_clip())
    assert guessed.metadata["unit"] == 0.01 and guessed.metadata["unit:source"] == "guess"
    assert guessed.metadata["unit:how"].startswith("heuristic: unit unknown, figure 170 units tall")


# --- the readers' unit= option ------------------------------------------------------------------------------


def _bvh(tmp_path: Path) -> Path:
    out = tmp_path / "fig.bvh"
    conversion.write(out, figure_clip().keyframed(np.arange(40)))
    return out


def test_bvh_unit_option_declares_the_unit(tmp_path: Path) -> None:
    path = _bvh(tmp_path)
    guessed = conversion.read(path)
    assert guessed.metadata["unit"] == 0.01 and guessed.metadata["unit:source"] == "guess"
    declared = conversion.read(path, unit="inch")
    assert declared.metadata["unit"] == 0.0254 and declared.metadata["unit:source"] == "user"
    assert declared.metadata["unit:how"] == "declared with -o unit=inch"
    assert conversion.read(path, unit="0.001").metadata["unit"] == 0.001
    with pytest.raises(OptionError, match=r"^reader 'bvh': option unit='yard' must be cm, mm, m, inch or a "):
        conversion.read(path, unit="yard")


def test_a_cm_tolerance_on_a_bvh_works_with_a_guessed_or_declared_unit(tmp_path: Path) -> None:
    path = _bvh(tmp_path)
    with pytest.warns(UserWarning, match=r"rests on a guessed unit .*-o unit=cm\|mm\|m\|inch\|NUMBER") as caught:
        guessed = conversion.convert(path, tmp_path / "g.bvh", tolerance="1cm")
    assert len([w for w in caught if "guessed unit" in str(w.message)]) == 1  # once, one line
    assert "\n" not in str(caught[0].message)
    assert guessed.stats is not None and guessed.stats.unit == 0.01
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        declared = conversion.convert(path, tmp_path / "d.bvh", tolerance="1cm", read_options={"unit": "cm"})
    assert declared.stats is not None and declared.stats.max_error_cm is not None
    assert declared.stats.max_error_cm <= 1.0 + 1e-9 and declared.stats.unit_source == "user"
    # Declared in mm, 1 cm is 10 units: a looser bound in scene units, so no more keys.
    mm = conversion.convert(path, tmp_path / "m.bvh", tolerance="1cm", read_options={"unit": "mm"})
    assert mm.stats is not None and mm.stats.num_keys <= declared.stats.num_keys


@pytest.mark.realdata
def test_asf_amc_unit_option_overrides_the_asf_length(shared_data: Path) -> None:
    amc = shared_data / "asfamc" / "02_01.amc"
    stored = conversion.read(amc)
    assert stored.metadata["unit"] == pytest.approx(0.0254 / 0.45) and stored.metadata["unit:source"] == "file"
    declared = conversion.read(amc, unit="cm")
    assert declared.metadata["unit"] == 0.01 and declared.metadata["unit:source"] == "user"
    asf = conversion.read(shared_data / "asfamc" / "02.asf", unit="mm")
    assert asf.metadata["unit"] == 0.001 and asf.metadata["unit:source"] == "user"
    for reader, path in (("amc", amc), ("asf", shared_data / "asfamc" / "02.asf")):
        with pytest.raises(OptionError, match=rf"^reader '{reader}': option unit='x' must be cm, mm, m, inch"):
            conversion.read(path, unit="x")


def test_cli_info_shows_a_declared_unit(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _bvh(tmp_path)
    assert main(["info", str(path), "-o", "unit=mm"]) == 0
    out = capsys.readouterr().out
    assert "unit      0.001 m per unit (user: declared with -o unit=mm)\n" in out
    assert main(["info", str(path), "-o", "unit=parsec"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "option unit='parsec' must be cm, mm, m, inch or a positive number" in err


# --- the clock's unit: a BVH Frame Time snaps to the rate it stands for ------------------------------------------


@pytest.mark.parametrize(("frame_time", "fps"), [
    (0.0333333, 30.0), (0.033333, 30.0), (0.008333, 120.0), (0.0083333, 120.0), (0.041667, 24.0),
    (0.016666666666666666, 60.0), (1.0, 1.0), (0.0417083750417, 24000 / 1001), (0.0333667, 30000 / 1001),
    (0.0166833, 60000 / 1001), (1001 / 120000, 120000 / 1001), (0.0125, 80.0),
])
def test_frame_time_snaps_to_whole_and_ntsc_rates(frame_time: float, fps: float) -> None:
    from mocapcompress_bvh._read import snap_fps

    assert snap_fps(frame_time) == fps


@pytest.mark.parametrize("frame_time", [0.0337, 0.00834, 0.0421, 2.5, 1 / 29.5])
def test_a_frame_time_far_from_any_rate_keeps_its_own(frame_time: float) -> None:
    from mocapcompress_bvh._read import snap_fps

    assert snap_fps(frame_time) == 1.0 / frame_time


def _manifest_frame_times(shared: Path) -> dict[str, str]:
    import csv

    with open(shared / "MANIFEST.tsv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh, delimiter="\t"))
    return {r["local_path"]: r["frame_time_fps"].split()[0] for r in rows if r["local_path"].startswith("bvh/")}


@pytest.mark.realdata
def test_every_shared_bvh_runs_at_its_snapped_rate_and_keeps_its_frame_time_text(shared_data: Path) -> None:
    times = _manifest_frame_times(shared_data)
    assert len(times) >= 40
    seen = set()
    for rel, text in sorted(times.items()):
        clip = conversion.read(shared_data / rel)
        t = float(text)
        expected = 24000 / 1001 if rel.endswith("pybvh_full_precision_frame_time.bvh") else float(round(1 / t))
        assert clip.fps == expected, rel
        assert abs(clip.fps * t - 1) <= 1e-4, rel
        header = (shared_data / rel).read_bytes().split(b"Frame Time:")[1].split()[0].decode()
        assert clip.metadata["bvh:frame_time"] == header, rel
        seen.add(clip.fps)
    assert {30.0, 120.0, 24.0, 60.0, 1.0, 24000 / 1001} <= seen


@pytest.mark.realdata
@pytest.mark.parametrize("name", ["02_01.bvh", "01_03.bvh", "fairmotion_pfnn_hierarchy.bvh",
                                  "pybvh_full_precision_frame_time.bvh"])
def test_written_back_the_frame_time_keeps_its_bytes(shared_data: Path, tmp_path: Path, name: str) -> None:
    src = shared_data / "bvh" / name
    text = src.read_bytes().split(b"Frame Time:")[1].split()[0]
    dense = tmp_path / "dense.bvh"
    conversion.convert(src, dense, method="none")  # every frame a key: a plain BVH
    assert b"\nFrame Time: " + text + b"\n" in dense.read_bytes()
    sparse = tmp_path / "sparse.bvh"
    conversion.convert(src, sparse)
    assert b"\nFrame Time: " + text + b"\n" in sparse.read_bytes()
    back = conversion.read(sparse)
    assert back.fps == conversion.read(src).fps  # the sidecar holds the snapped rate and reads back


@pytest.mark.realdata
def test_a_sidecar_written_before_snapping_still_reads(shared_data: Path, tmp_path: Path) -> None:
    import json

    sparse = tmp_path / "walk.bvh"
    conversion.convert(shared_data / "bvh" / "02_01.bvh", sparse)
    side = tmp_path / "walk.keys.json"
    doc = json.loads(side.read_text())
    assert doc["fps"] == 120.0 and doc["frame_time"] == "0.008333"
    doc["fps"] = 1 / 0.008333  # what the writer stored before: 120.0048
    del doc["scene"]
    side.write_text(json.dumps(doc))
    back = conversion.read(sparse)
    assert back.fps == 120.0 and back.metadata["unit:source"] == "guess"


@pytest.mark.realdata
def test_bvh_to_usd_runs_at_the_snapped_rate(shared_data: Path, tmp_path: Path) -> None:
    pytest.importorskip("pxr")
    from pxr import Usd

    out = tmp_path / "pfnn.usda"
    conversion.convert(shared_data / "bvh" / "fairmotion_pfnn_hierarchy.bvh", out)  # Frame Time: 0.0333333
    stage = Usd.Stage.Open(str(out))
    assert stage.GetTimeCodesPerSecond() == 30.0
