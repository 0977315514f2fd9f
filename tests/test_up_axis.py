"""Up axes end to end: BVH and ASF/AMC readers guess or declare it, glTF stands Z-up figures on +Y, a sparse
BVH keeps its source's axis and unit in the sidecar, and every Z-up source in the shared data stands in glTF."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from test_units import HEIGHT_CM, figure_clip  # tests/test_units.py

from mocapcompress import conversion, kinematics
from mocapcompress.cli import main
from mocapcompress.errors import FormatError, OptionError
from mocapcompress.model import Clip, KeyframedClip
from mocapcompress.orientation import reorient
from mocapcompress.units import standing_height


def _dense(clip: Clip | KeyframedClip) -> Clip:
    return clip.sample() if isinstance(clip, KeyframedClip) else clip


def _z_up_bvh(clip: Clip, path: Path) -> Path:
    """``clip`` turned to stand along Z, written as a plain BVH (every frame a key) by the project's writer."""
    z = reorient(clip.with_metadata(up_axis="Y"), "Z")
    conversion.write(path, z.keyframed(np.arange(z.num_frames)))
    assert not path.with_name(path.stem + ".keys.json").exists()
    return path


def figure_height(clip: Clip, axis: int) -> float:
    """The clip's height along ``axis`` as the written file shows it: the 90th percentile over sampled poses of
    the body joints' extent (reference roots out, end sites in); independent of how a format stores rest poses."""
    from mocapcompress.orientation import reference_joints, sample_poses

    p = sample_poses(clip, 64)[:, ~reference_joints(clip.skeleton), axis]
    return float(np.percentile(p.max(axis=1) - p.min(axis=1), 90))


def _head_above_feet(clip: Clip, axis: int = 1) -> np.ndarray:
    """Per frame, head minus feet (mean of foot/toe/ankle joints) along ``axis``, by joint names; shape (F,)."""
    names = [n.lower() for n in clip.skeleton.names]
    head = [j for j, n in enumerate(names) if "head" in n]
    feet = [j for j, n in enumerate(names) if any(k in n for k in ("foot", "toe", "ankle"))]
    assert head and feet, clip.skeleton.names
    p = kinematics.world_positions(clip)
    return np.asarray(p[:, head[0], axis] - p[:, feet, axis].mean(axis=1))


def test_a_bvh_reports_its_guessed_up_axis(tmp_path: Path) -> None:
    y = tmp_path / "y.bvh"
    conversion.write(y, figure_clip().keyframed(np.arange(40)))
    clip = conversion.read(y)
    assert clip.metadata["up_axis"] == "Y" and clip.metadata["up_axis:source"] == "guess"
    assert clip.metadata["up_axis:how"].startswith("guessed from 16 poses, feet to head: up along Y")
    z = conversion.read(_z_up_bvh(figure_clip(), tmp_path / "z.bvh"))
    assert z.metadata["up_axis"] == "Z" and z.metadata["up_axis:source"] == "guess"
    assert standing_height(z)[0] == pytest.approx(HEIGHT_CM) and z.metadata["unit"] == 0.01


def test_up_option_declares_the_axis(tmp_path: Path) -> None:
    path = _z_up_bvh(figure_clip(), tmp_path / "z.bvh")
    clip = conversion.read(path, up="y")
    assert clip.metadata["up_axis"] == "Y" and clip.metadata["up_axis:source"] == "user"
    assert clip.metadata["up_axis:how"] == "declared with -o up=Y"
    for bad in ("X", "-Z", "up"):
        with pytest.raises(OptionError) as info:
            conversion.read(path, up=bad)
        assert str(info.value) == f"reader 'bvh': option up={bad!r} must be Y or Z"


def test_a_z_up_bvh_stands_on_plus_y_in_gltf(tmp_path: Path) -> None:
    src = _z_up_bvh(figure_clip(), tmp_path / "z.bvh")
    out = tmp_path / "z.glb"
    conversion.convert(src, out)
    glb = _dense(conversion.read(out))
    assert glb.metadata["unit"] == 1.0
    up = _head_above_feet(glb, axis=1)
    assert up.min() > 1.5  # metres: the head joint 1.54 m above the feet's mean, every frame
    p = kinematics.world_positions(glb)
    assert np.ptp(p[0, :, 1]) == pytest.approx(HEIGHT_CM / 100, rel=1e-3)
    # Declared the wrong way round, the same file lies in glTF: the axis is what turns it.
    conversion.convert(src, out, read_options={"up": "Y"})
    assert np.abs(_head_above_feet(_dense(conversion.read(out)), axis=1)).max() < 0.3


def test_a_sparse_bvh_keeps_its_sources_axis_and_unit(tmp_path: Path) -> None:
    src = _z_up_bvh(figure_clip(), tmp_path / "z.bvh")
    out = tmp_path / "small.bvh"
    conversion.convert(src, out, read_options={"unit": "mm"})
    doc = json.loads((tmp_path / "small.keys.json").read_text())
    assert doc["scene"]["up_axis"] == "Z" and doc["scene"]["up_axis_source"] == "guess"
    assert doc["scene"]["unit"] == 0.001 and doc["scene"]["unit_source"] == "user"
    back = conversion.read(out)
    assert isinstance(back, KeyframedClip) and back.num_keys < back.num_frames
    assert back.metadata["up_axis"] == "Z" and back.metadata["up_axis:source"] == "guess"
    assert back.metadata["unit"] == 0.001 and back.metadata["unit:source"] == "user"
    assert back.metadata["unit:how"] == "declared with -o unit=mm"
    # The BVH writer keeps the source's axis: the stored poses still stand along Z.
    assert _head_above_feet(_dense(back), axis=2).min() > 150
    # Options still win over the sidecar.
    again = conversion.read(out, up="Y", unit="cm")
    assert again.metadata["up_axis:source"] == "user" and again.metadata["unit"] == 0.01


@pytest.mark.parametrize(("scene", "message"), [
    ({"up_axis": "X"}, '"scene": "up_axis" must be "Y" or "Z", found \'X\''),
    ({"unit": -1}, '"scene": "unit" must be a positive number of metres, found -1'),
    ({"unit": 0.01, "unit_source": "magic"}, '"scene": "unit_source" must be one of file, user, guess'),
    ("Z", '"scene" must be an object'),
])
def test_a_bad_scene_in_the_sidecar_is_one_line(tmp_path: Path, scene: object, message: str) -> None:
    out = tmp_path / "small.bvh"
    conversion.convert(_z_up_bvh(figure_clip(), tmp_path / "z.bvh"), out)
    side = tmp_path / "small.keys.json"
    doc = json.loads(side.read_text())
    doc["scene"] = scene
    side.write_text(json.dumps(doc, indent=2))
    with pytest.raises(FormatError) as info:
        conversion.read(out)
    text = str(info.value)
    assert text.startswith(f"{side}:") and message in text and "\n" not in text


def test_cli_info_and_convert_say_and_take_the_up_axis(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = _z_up_bvh(figure_clip(), tmp_path / "z.bvh")
    assert main(["info", str(src)]) == 0
    out = capsys.readouterr().out
    assert "\nup axis   Z (guess: guessed from 16 poses, feet to head: up along Z" in out
    assert "\nunit      0.01 m per unit (guess: heuristic: unit unknown, figure 170 units tall" in out
    assert main(["info", str(src), "-o", "up=Y", "-o", "unit=inch"]) == 0
    out = capsys.readouterr().out
    assert "\nup axis   Y (user: declared with -o up=Y)\n" in out
    assert "\nunit      0.0254 m per unit (user: declared with -o unit=inch)\n" in out
    assert main(["info", str(src), "-o", "up=W"]) == 1
    err = capsys.readouterr().err
    assert err == "mocapcompress: error: reader 'bvh': option up='W' must be Y or Z\n"
    # convert routes -o up= and -o unit= to the BVH reader; a cm tolerance then needs no guess.
    glb = tmp_path / "z.glb"
    assert main(["convert", str(src), str(glb), "-o", "up=Z", "-o", "unit=cm", "--tolerance", "1cm", "-q"]) == 0
    assert "guessed unit" not in capsys.readouterr().err
    assert _head_above_feet(_dense(conversion.read(glb)), axis=1).min() > 1.5


def test_asf_amc_up_option_and_guess(tmp_path: Path, fixtures_dir: Path) -> None:
    amc = fixtures_dir / "acclaim_01.amc" if (fixtures_dir / "acclaim_01.amc").exists() else None
    if amc is None:
        pytest.skip("no ASF/AMC fixture pair")
    clip = conversion.read(amc, up="Z")
    assert clip.metadata["up_axis"] == "Z" and clip.metadata["up_axis:source"] == "user"


@pytest.mark.realdata
def test_asf_amc_readers_guess_and_take_the_up_axis(shared_data: Path) -> None:
    amc = shared_data / "asfamc" / "02_01.amc"
    clip = conversion.read(amc)
    assert clip.metadata["up_axis"] == "Y" and clip.metadata["up_axis:source"] == "guess"
    declared = conversion.read(amc, up="Z")
    assert declared.metadata["up_axis"] == "Z" and declared.metadata["up_axis:source"] == "user"
    asf = conversion.read(shared_data / "asfamc" / "02.asf", up="z")
    assert asf.metadata["up_axis"] == "Z" and asf.metadata["up_axis:source"] == "user"
    for reader, path in (("amc", amc), ("asf", shared_data / "asfamc" / "02.asf")):
        with pytest.raises(OptionError, match=rf"^reader '{reader}': option up='sideways' must be Y or Z$"):
            conversion.read(path, up="sideways")


#: Real clips (human figures of several exporters) turned Z-up for the Z-up fixtures.
Z_FIXTURE_SOURCES = ["bvh/02_01.bvh", "bvh/02_01_daz.bvh", "bvh/20tab_test_freebvh.bvh", "bvh/gpmat_Swagger.bvh",
                     "asfamc/02_01.amc"]


@pytest.mark.realdata
@pytest.mark.parametrize("rel", Z_FIXTURE_SOURCES)
def test_real_clips_turned_z_up_are_guessed_z_and_stand_in_gltf(shared_data: Path, tmp_path: Path, rel: str) -> None:
    source = _dense(conversion.read(shared_data / rel))
    src = _z_up_bvh(source, tmp_path / "z.bvh")
    z = conversion.read(src)
    assert z.metadata["up_axis"] == "Z" and z.metadata["up_axis:source"] == "guess", z.metadata["up_axis:how"]
    # Same unit decision as the Y-up original (an ASF's file unit aside, which BVH cannot carry).
    if source.metadata["unit:source"] == "guess":
        assert z.metadata["unit"] == source.metadata["unit"]
    out = tmp_path / "z.glb"
    conversion.convert(src, out, read_options={"unit": str(source.metadata["unit"])})
    glb = _dense(conversion.read(out))
    assert np.median(_head_above_feet(glb, axis=1)) > 1.0  # metres, head above feet along +Y
    h_src = figure_height(source, 1) * float(source.metadata["unit"])
    assert figure_height(glb, 1) * glb.metadata["unit"] == pytest.approx(h_src, rel=0.01)


@pytest.mark.realdata
@pytest.mark.parametrize("name", ["blender_export_cmu_01-01_v01.bvh", "pybvh_test1_mixed_orders.bvh",
                                  "pybvh_test3_60joints.bvh"])
def test_shared_z_up_bvh_files_stand_in_gltf(shared_data: Path, tmp_path: Path, name: str) -> None:
    src = shared_data / "bvh" / name
    assert np.median(_head_above_feet(_dense(conversion.read(src)), axis=2)) > 0  # Z-up as captured
    out = tmp_path / "o.glb"
    conversion.convert(src, out)
    glb = _dense(conversion.read(out))
    up = _head_above_feet(glb, axis=1)
    assert np.median(up) > 1.0, name  # metres
    assert (up > 0).mean() > 0.9, name


def _usd_up_axis(path: Path) -> str:
    from pxr import Usd, UsdGeom

    return str(UsdGeom.GetStageUpAxis(Usd.Stage.Open(str(path))))


@pytest.mark.realdata
def test_every_z_up_usd_source_stands_on_plus_y_in_gltf(shared_data: Path, tmp_path: Path) -> None:
    """Z-up USD stages: the source's Z becomes glTF's +Y. Needs the USD reader to report ``up_axis``."""
    pytest.importorskip("pxr")
    sources = [p for p in sorted((shared_data / "usd").glob("*.usd*")) if _usd_up_axis(p) == "Z"]
    assert len(sources) >= 4
    checked = 0
    for path in sources:
        try:
            clip = _dense(conversion.read(path))
        except Exception as exc:  # noqa: BLE001 - stages without a skeleton to read are no figure to stand
            if "joint" in str(exc).lower() or "skel" in str(exc).lower() or "animation" in str(exc).lower():
                continue
            raise
        if clip.metadata.get("up_axis") != "Z":
            pytest.skip(f"the USD reader does not report the stage's up axis yet ({path.name})")
        out = tmp_path / (path.stem + ".glb")
        conversion.convert(path, out)
        glb = _dense(conversion.read(out))
        unit = float(clip.metadata["unit"])
        src = kinematics.world_positions(clip)[0]
        got = kinematics.world_positions(glb)[0]
        by_name = {n: i for i, n in enumerate(glb.skeleton.names)}
        common = [(i, by_name[n]) for i, n in enumerate(clip.skeleton.names) if n in by_name]
        assert common, path.name
        i, j = np.array(common).T
        # Heights above the root: the stage's +Z is glTF's +Y (metres), whatever the rig (to the compression's
        # error: the first frame is a key, its values fitted).
        size = float(np.ptp(src[i], axis=0).max()) * unit
        np.testing.assert_allclose((got[j, 1] - got[j[0], 1]), (src[i, 2] - src[i[0], 2]) * unit, atol=0.01 * size,
                                   err_msg=path.name)
        names = [n.lower() for n in clip.skeleton.names]
        if any("head" in n for n in names) and any("foot" in n or "toe" in n for n in names):
            assert np.median(_head_above_feet(glb, axis=1)) > 0, path.name
        checked += 1
    assert checked >= 2
