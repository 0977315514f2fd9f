"""ASF/AMC reader on the project's own fixtures: parsing, conventions, pairing, errors."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

import mocapcompress as mc
from mocapcompress import kinematics
from mocapcompress.cli import main
from mocapcompress.errors import FormatError, OptionError
from mocapcompress.host.registry import get_registry

S2 = np.sqrt(0.5)


@pytest.fixture
def acclaim(fixtures_dir: Path) -> Path:
    return fixtures_dir / "acclaim_01.amc"


def positions(clip: mc.Clip) -> dict[str, np.ndarray]:
    p = kinematics.world_positions(clip)
    return {name: p[:, j] for j, name in enumerate(clip.skeleton.names)}


def test_registered_by_extension_and_content(acclaim: Path, fixtures_dir: Path) -> None:
    reg = get_registry()
    assert reg.reader_for(acclaim, None).item.name == "amc"
    assert reg.reader_for(fixtures_dir / "acclaim.asf", None).item.name == "asf"
    amc_reader = reg.readers["amc"].item
    asf_reader = reg.readers["asf"].item
    head_amc = acclaim.read_bytes()[:4096]
    head_asf = (fixtures_dir / "acclaim.asf").read_bytes()[:4096]
    assert amc_reader.sniff(head_amc) and not amc_reader.sniff(head_asf)
    assert asf_reader.sniff(head_asf) and not asf_reader.sniff(head_amc)
    assert not amc_reader.sniff(b"HIERARCHY\nROOT Hips\n") and not asf_reader.sniff(b"\xff\xfe\x00garbage")


def test_skeleton_layout(acclaim: Path) -> None:
    clip = mc.read(acclaim)
    sk = clip.skeleton
    # Depth-first hierarchy order; an end site at the tip of every leaf bone.
    assert sk.names == ("root", "spine", "arm", "arm_end", "stub", "stub_end", "tail", "tail_end")
    assert list(sk.parents) == [-1, 0, 1, 2, 1, 4, 0, 6]
    assert list(sk.is_end) == [False, False, False, True, False, True, False, True]
    # A joint sits at its parent bone's tip; the arm's direction (2 0 0) is normalised.
    np.testing.assert_allclose(sk.offsets[sk.index("arm")], [0, 2, 0])
    np.testing.assert_allclose(sk.offsets[sk.index("arm_end")], [3, 0, 0])
    np.testing.assert_allclose(sk.offsets[sk.index("tail_end")], [0, -1.5, 0])
    assert clip.num_frames == 3 and clip.fps == 120.0


def test_metadata_channels_orders_units(acclaim: Path) -> None:
    clip = mc.read(acclaim)
    md = clip.metadata
    assert md["asf:channels"] == (
        ("TX", "TY", "TZ", "RZ", "RY", "RX"), ("rz", "rx", "ry"), ("rz",), (), (), (), ("l",), ()
    )
    # Fixed-axes root order RZ RY RX is intrinsic XYZ; the spine's rz rx ry is intrinsic YXZ.
    assert md["euler_orders"] == ("XYZ", "YXZ", "ZYX", "ZYX", "ZYX", "ZYX", "ZYX", "ZYX")
    assert md["unit"] == pytest.approx(0.0254)  # length 1.0: plain inches
    assert md["asf:name"] == "fixture" and md["asf:version"] == "1.10"
    assert md["asf:documentation"].startswith("Four bones exercising the syntax")
    assert md["amc:angle"] == "rad" and md["amc:fully_specified"] is True


def test_world_positions_match_hand_derivation(acclaim: Path) -> None:
    """Frame values chosen so the Acclaim conventions give positions derived by hand.

    Frame 2: root at (1, 2, 3) turned 90 deg about z; the spine's rx = 90 deg
    acts about its local x, which the axis line (0 0 90) points along global
    +y; the tail's length dof adds 0.5. Frame 3: root RZ = RX = 90 deg in the
    order RZ RY RX (z first, about fixed axes) and the arm's rz = 45 deg.
    """
    p = positions(mc.read(acclaim))
    expect = {
        "root": [[0, 0, 0], [1, 2, 3], [0, 0, 0]],
        "arm": [[0, 2, 0], [-1, 2, 3], [-2, 0, 0]],
        "arm_end": [[3, 2, 0], [-1, 2, 0], [-2 - 3 * S2, 0, 3 * S2]],
        "stub_end": [[0, 2, 1], [-1, 3, 3], [-2, -1, 0]],
        "tail_end": [[0, -1.5, 0], [3, 2, 3], [1.5, 0, 0]],
    }
    for name, want in expect.items():
        np.testing.assert_allclose(p[name], want, atol=1e-12, err_msg=name)


def test_degrees_and_radians_agree(acclaim: Path, tmp_path: Path, fixtures_dir: Path) -> None:
    text = acclaim.read_text()
    deg = text.replace(":RADIANS", ":DEGREES")
    deg = deg.replace("1.5707963267948966", "90").replace("0.7853981633974483", "45")
    (tmp_path / "deg_01.amc").write_text(deg)
    shutil.copy(fixtures_dir / "acclaim.asf", tmp_path / "deg.asf")
    a, b = mc.read(acclaim), mc.read(tmp_path / "deg_01.amc")
    np.testing.assert_allclose(kinematics.world_positions(a), kinematics.world_positions(b), atol=1e-12)
    # Without a header the ASF angle unit (deg) applies.
    (tmp_path / "deg_01.amc").write_text(deg.replace(":DEGREES\n", ""))
    c = mc.read(tmp_path / "deg_01.amc")
    assert c.metadata["amc:angle"] == "deg"
    np.testing.assert_allclose(kinematics.world_positions(c), kinematics.world_positions(a), atol=1e-12)


def test_crlf_and_lf_read_the_same(acclaim: Path, tmp_path: Path, fixtures_dir: Path) -> None:
    assert b"\r\n" in acclaim.read_bytes()
    (tmp_path / "lf_01.amc").write_bytes(acclaim.read_bytes().replace(b"\r\n", b"\n"))
    (tmp_path / "lf.asf").write_bytes(fixtures_dir.joinpath("acclaim.asf").read_bytes().replace(b"\n", b"\r\n"))
    a, b = mc.read(acclaim), mc.read(tmp_path / "lf_01.amc")
    np.testing.assert_array_equal(a.rotations, b.rotations)
    np.testing.assert_array_equal(a.translations, b.translations)


def test_skeleton_and_fps_options(acclaim: Path, tmp_path: Path) -> None:
    moved = tmp_path / "walk.amc"  # no subject prefix match beside it
    shutil.copy(acclaim, moved)
    with pytest.raises(FormatError) as exc:
        mc.read(moved)
    assert str(exc.value) == f"{moved}: no skeleton for this motion: walk.asf is not beside it; pass --skeleton FILE.asf"
    clip = mc.read(moved, skeleton=str(acclaim.with_name("acclaim.asf")), fps="30")
    assert clip.fps == 30.0 and clip.num_frames == 3
    with pytest.raises(OptionError):
        mc.read(acclaim, frame_rate=30)
    with pytest.raises(FormatError, match="fps must be a positive number"):
        mc.read(acclaim, fps=0.0)


def test_asf_alone_is_a_rest_pose(fixtures_dir: Path) -> None:
    clip = mc.read(fixtures_dir / "acclaim.asf")
    assert clip.num_frames == 1
    rest = positions(mc.read(fixtures_dir / "acclaim_01.amc"))
    for name, p in positions(clip).items():
        np.testing.assert_allclose(p[0], rest[name][0], atol=1e-12)  # frame 1 of the AMC is all zeros


def test_cli_info_shows_channels_and_unit(acclaim: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", str(acclaim), "--fps", "60"]) == 0
    out = capsys.readouterr().out
    assert "frames    3 at 60 fps" in out
    assert "unit      0.0254 m per unit (file: ASF length 1: 1 unit = 1/1 inch)" in out
    assert "  root  [TX TY TZ RZ RY RX]\n    spine  [rz rx ry]\n      arm  [rz]\n        End Site\n" in out


def test_a_bone_without_dof_may_be_omitted_but_not_given_values(acclaim: Path, tmp_path: Path, fixtures_dir: Path) -> None:
    shutil.copy(fixtures_dir / "acclaim.asf", tmp_path / "x.asf")
    bad = acclaim.read_text().replace("stub\n", "stub 0\n")
    (tmp_path / "x_01.amc").write_text(bad)
    with pytest.raises(FormatError) as exc:
        mc.read(tmp_path / "x_01.amc")
    assert str(exc.value) == f"{tmp_path / 'x_01.amc'}:13: bone 'stub' has 1 value, its dof (none) needs 0"


BAD = {
    "unknown_section.asf": "57: unknown section ':skin' (known: :version, :name, :units, :documentation, :root, :bonedata, :hierarchy)",
    "undefined_bone.asf": "60: hierarchy names bone 'ghost', which :bonedata does not define",
    "cyclic.asf": "62: cyclic hierarchy: bone 'arm' is its own ancestor",
    "two_parents.asf": "61: bone 'stub' already has parent 'spine' (line 60)",
    "bad_direction.asf": "44: bone 'stub' direction: 'O' is not a number",
    "unclosed_bone.asf": "40: 'begin' inside the bone block opened at line 32 (missing 'end')",
    "limits_count.asf": "26: bone 'spine' limits (one pair per dof) needs 6 numbers, got 4",
    "bad_dof.asf": "38: bone 'arm': dof 'rw' is not one of rx ry rz tx ty tz l",
    "wrong_count.amc": "13: bone 'arm' has 2 values, its dof (rz) needs 1",
    "non_numeric.amc": "12:9: bone 'spine': value '1.57O7963267948966' is not a number",
    "unknown_bone.amc": "14:1: bone 'elbow' is not in acclaim.asf",
    "missing_bone.amc": "16: frame 3 has no line for bone 'tail' (its dof l needs 1 value)",
    "frame_gap.amc": "16: frame 4 follows frame 2; frames must be consecutive",
    "unknown_header.amc": "5: unknown header keyword ':SAMPLES-PER-SECOND' (known: :FULLY-SPECIFIED, :DEGREES, :RADIANS)",
    "not_finite.amc": "15:6: bone 'tail': value 'inf' is not finite",
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_input_golden_messages(name: str, fixtures_dir: Path) -> None:
    path = fixtures_dir / "bad" / name
    opts = {"skeleton": str(fixtures_dir / "acclaim.asf")} if name.endswith(".amc") else {}
    with pytest.raises(FormatError) as exc:
        mc.read(path, **opts)
    assert str(exc.value) == f"{path}:{BAD[name]}"
    assert exc.value.path == str(path) and exc.value.line == int(BAD[name].split(":")[0])


def test_every_bad_fixture_has_a_golden_message(fixtures_dir: Path) -> None:
    on_disk = {p.name for p in (fixtures_dir / "bad").iterdir() if p.suffix in (".asf", ".amc")}
    assert on_disk == set(BAD)


def test_bad_skeleton_reported_when_reading_the_motion(fixtures_dir: Path) -> None:
    bad = fixtures_dir / "bad" / "cyclic.asf"
    with pytest.raises(FormatError) as exc:
        mc.read(fixtures_dir / "acclaim_01.amc", skeleton=str(bad))
    assert str(exc.value).startswith(f"{bad}:62: cyclic hierarchy")


def test_cli_reports_a_bad_motion_in_one_line(fixtures_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = fixtures_dir / "bad" / "wrong_count.amc"
    assert main(["info", str(path), "--skeleton", str(fixtures_dir / "acclaim.asf")]) == 1
    assert capsys.readouterr().err == f"mocapcompress: error: {path}:{BAD['wrong_count.amc']}\n"


def _pair(tmp_path: Path, bones: str, root: str, frame: str, units: str = "angle deg", header: str = ":DEGREES") -> mc.Clip:
    """Read a one-bone-chain ASF/AMC pair written from the given pieces."""
    (tmp_path / "t.asf").write_text(
        f":version 1.10\n:name t\n:units\n  length 1.0\n  {units}\n:root\n{root}\n:bonedata\n{bones}\n"
        ":hierarchy\n  begin\n    root b\n  end\n"
    )
    (tmp_path / "t_1.amc").write_text(f"{header}\n1\n{frame}\n")
    return mc.read(tmp_path / "t_1.amc")


ROOT = "  order TX TY TZ RX RY RZ\n  axis XYZ\n  position 0 0 0\n  orientation 0 0 0"


def test_translation_dof_moves_the_bone_start_along_its_axes(tmp_path: Path) -> None:
    bone = "  begin\n  name b\n  direction 1 0 0\n  length 1\n  axis 0 0 90 XYZ\n  dof tx\n  end"
    p = positions(_pair(tmp_path, bone, ROOT, "root 0 0 0 0 0 0\nb 2"))
    np.testing.assert_allclose(p["b"][0], [0, 2, 0], atol=1e-12)  # local x is global +y
    np.testing.assert_allclose(p["b_end"][0], [1, 2, 0], atol=1e-12)


def test_root_preset_position_and_orientation_offset_the_motion(tmp_path: Path) -> None:
    root = "  order TX TY TZ RX RY RZ\n  axis XYZ\n  position 1 0 0\n  orientation 0 0 90"
    bone = "  begin\n  name b\n  direction 1 0 0\n  length 1\n  axis 0 0 0 XYZ\n  end"
    p = positions(_pair(tmp_path, bone, root, "root 1 0 0 0 0 0"))
    np.testing.assert_allclose(p["root"][0], [2, 0, 0], atol=1e-12)
    np.testing.assert_allclose(p["b_end"][0], [2, 1, 0], atol=1e-12)


def test_asf_angles_in_radians_amc_in_degrees(tmp_path: Path) -> None:
    bone = "  begin\n  name b\n  direction 0 0 1\n  length 1\n  axis 0 0 1.5707963267948966 XYZ\n  dof rx\n  end"
    clip = _pair(tmp_path, bone, ROOT, "root 0 0 0 0 0 0\nb 90", units="angle rad")
    # rx = 90 deg about the bone's x axis, which the axis line turns onto global +y.
    np.testing.assert_allclose(positions(clip)["b_end"][0], [1, 0, 0], atol=1e-12)
    assert clip.metadata["amc:angle"] == "deg"


def test_interleaved_root_order(tmp_path: Path) -> None:
    root = "  order RZ TX RY TY RX TZ\n  axis XYZ\n  position 0 0 0\n  orientation 0 0 0"
    bone = "  begin\n  name b\n  direction 0 1 0\n  length 1\n  axis 0 0 0 XYZ\n  end"
    clip = _pair(tmp_path, bone, root, "root 90 1 0 2 90 3")
    p = positions(clip)
    np.testing.assert_allclose(p["root"][0], [1, 2, 3], atol=1e-12)
    # RZ then RX about fixed axes: Rx(90) Rz(90) takes +y to -x.
    np.testing.assert_allclose(p["b_end"][0] - p["root"][0], [-1, 0, 0], atol=1e-12)
    assert clip.metadata["euler_orders"][0] == "XYZ"


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda t: t.replace(":name t\n", ":name t\n:name u\n"), "3: section :name appears twice (first at line 2)"),
        (lambda t: t.replace("    root b\n", "    root\n"), "18: bone 'b' (defined at line 12) is not attached to the hierarchy"),
        (lambda t: t.replace("length 1\n", "length -1\n"), "15: bone 'b' has a negative length -1"),
        (lambda t: t.replace("  length 1\n", "  length 1\n  colour red\n"), "16: unknown bone entry 'colour'"),
        (lambda t: t.replace("angle deg", "angle grad"), "5: angle unit must be deg or rad, got 'grad'"),
        (lambda t: "stray\n" + t, "1: expected a ':keyword' section, got 'stray'"),
    ],
)
def test_more_asf_errors(edit, message: str, tmp_path: Path) -> None:
    bone = "  begin\n  name b\n  direction 0 1 0\n  length 1\n  axis 0 0 0 XYZ\n  end"
    _pair(tmp_path, bone, ROOT, "root 0 0 0 0 0 0")
    asf = tmp_path / "t.asf"
    asf.write_text(edit(asf.read_text()))
    with pytest.raises(FormatError) as exc:
        mc.read(asf)
    assert str(exc.value) == f"{asf}:{message}"


def _basic(axis: str, deg: float) -> np.ndarray:
    """Column-vector rotation matrix about one coordinate axis."""
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    i = "xyz".index(axis.lower())
    m = np.eye(3)
    a, b = (i + 1) % 3, (i + 2) % 3  # cyclic, so the y rotation gets its sign right
    m[a, a], m[a, b], m[b, a], m[b, b] = c, -s, s, c
    return m


def _fixed_axes(letters: str, angles) -> np.ndarray:
    """Apply the letters' rotations one after another about fixed axes (first letter first)."""
    m = np.eye(3)
    for letter, angle in zip(letters, angles):
        m = _basic(letter, angle) @ m
    return m


def _nums(a) -> str:
    return " ".join(repr(float(x)) for x in a)


@pytest.mark.parametrize("seed", range(6))
def test_any_axis_and_dof_order_follows_c_m_cinv(seed: int, tmp_path: Path) -> None:
    """Two-bone chains with random axis orders, dof orders and values, against matrix FK."""
    rng = np.random.default_rng(seed)
    orders = ["".join(rng.permutation(list("XYZ"))) for _ in range(3)]
    dofs = [[f"r{a}" for a in rng.permutation(list("xyz"))[: rng.integers(1, 4)]] for _ in range(2)]
    axes = rng.uniform(-90, 90, size=(2, 3))
    dirs = rng.normal(size=(2, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    lengths = rng.uniform(0.5, 2.0, size=2)
    root_order = ["TX", "TY", "TZ"] + [f"R{a}" for a in orders[2]]
    bones = ""
    for k, name in enumerate(("a", "b")):
        bones += (
            f"  begin\n    name {name}\n    direction {_nums(dirs[k])}\n    length {float(lengths[k])!r}\n"
            f"    axis {_nums(axes[k])} {orders[k]}\n    dof {' '.join(dofs[k])}\n  end\n"
        )
    (tmp_path / "r.asf").write_text(
        f":version 1.10\n:name r\n:root\n  order {' '.join(root_order)}\n  axis XYZ\n  position 0 0 0\n"
        f"  orientation 0 0 0\n:bonedata\n{bones}:hierarchy\n  begin\n    root a\n    a b\n  end\n"
    )
    root_vals = rng.uniform(-180, 180, size=6)
    vals = [rng.uniform(-180, 180, size=len(d)) for d in dofs]
    (tmp_path / "r_1.amc").write_text(
        ":FULLY-SPECIFIED\n:DEGREES\n1\n"
        f"root {_nums(root_vals)}\n"
        f"a {_nums(vals[0])}\nb {_nums(vals[1])}\n"
    )
    p = positions(mc.read(tmp_path / "r_1.amc"))
    # Independent FK with matrices: world_b = world_parent @ C M C^T.
    world = _fixed_axes(orders[2], root_vals[3:])
    start = root_vals[:3]
    for k, name in enumerate(("a", "b")):
        c = _fixed_axes(orders[k], axes[k])
        m = _fixed_axes("".join(d[1] for d in dofs[k]), vals[k])
        world = world @ c @ m @ c.T
        np.testing.assert_allclose(p[name][0], start, atol=1e-9, err_msg=name)
        start = start + world @ (lengths[k] * dirs[k])
    np.testing.assert_allclose(p["b_end"][0], start, atol=1e-9)


def test_cli_converts_a_motion_to_bvh(acclaim: Path, tmp_path: Path) -> None:
    out = tmp_path / "walk.bvh"
    assert main(["convert", str(acclaim), str(out), "--fps", "30", "--method", "none"]) == 0
    back = mc.read(out)
    back = back.sample() if isinstance(back, mc.KeyframedClip) else back
    assert back.fps == pytest.approx(30.0) and back.num_frames == 3
    src = mc.read(acclaim, fps=30)
    want = positions(src)
    got = positions(back)
    for name in src.skeleton.names:
        if name in got:
            np.testing.assert_allclose(got[name], want[name], atol=1e-4, err_msg=name)
    assert set(src.skeleton.names) - set(got) <= {n for n, e in zip(src.skeleton.names, src.skeleton.is_end) if e}


def test_convert_never_writes_over_the_skeleton_it_read(fixtures_dir: Path, tmp_path: Path) -> None:
    shutil.copy(fixtures_dir / "acclaim.asf", tmp_path / "acclaim.asf")
    shutil.copy(fixtures_dir / "acclaim_01.amc", tmp_path / "acclaim_01.amc")
    before = (tmp_path / "acclaim.asf").read_bytes()
    with pytest.raises(mc.MocapError, match="refusing to write the output onto the input file"):
        mc.convert(tmp_path / "acclaim_01.amc", tmp_path / "acclaim.asf", to_format="bvh", method="none")
    assert (tmp_path / "acclaim.asf").read_bytes() == before
