"""BVH reader: conventions on handwritten fixtures, and every shared BVH file against MANIFEST.tsv."""

from __future__ import annotations

import csv
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mocapcompress import conversion
from mocapcompress.errors import FormatError
from mocapcompress.model import Clip
from mocapcompress_bvh import sniff

SHARED_BVH = sorted((Path(__file__).resolve().parents[1].parent / "shared" / "data" / "bvh").glob("*.bvh"))


def _same_rotation(q: np.ndarray, order: str, angles: list[float]) -> None:
    expected = Rotation.from_euler(order, angles, degrees=True).as_quat()
    assert abs(abs(float(np.dot(q, expected))) - 1.0) < 1e-12, (order, angles)


def test_mixed_orders_six_channels_and_partial_channels(fixtures_dir: Path) -> None:
    clip = conversion.read(fixtures_dir / "bvh_mixed_orders.bvh")
    assert isinstance(clip, Clip)
    sk = clip.skeleton
    assert sk.names == ("rig:Hips", "rig:Spine", "rig:Head", "rig:Head_end", "rig:Arm", "rig:Hand")
    assert sk.parents.tolist() == [-1, 0, 1, 2, 0, 4]
    assert sk.is_end.tolist() == [False, False, False, True, False, False]
    assert clip.fps == pytest.approx(25.0)
    # Frame 0: "10 20 30 0.5 90 -1.5 | 15 -25 35 | 40 50 -60 | 4.5 8 0.25 5 -10 15 | 30 2.5"
    r, t = clip.rotations[0], clip.translations[0]
    _same_rotation(r[0], "ZXY", [10, 20, 30])  # rotation channels listed before position channels
    _same_rotation(r[1], "XYZ", [15, -25, 35])
    _same_rotation(r[2], "YZX", [40, 50, -60])
    _same_rotation(r[4], "ZYX", [5, -10, 15])  # a non-root joint with 6 channels
    _same_rotation(r[5], "ZXY", [30, 0, 0])  # one rotation channel: the other axes are zero
    np.testing.assert_allclose(t[0], [0.5, 90, -1.5])  # position channels replace the root OFFSET (1 2 3)
    np.testing.assert_allclose(t[1], [0, 10, 0])  # no position channels: the OFFSET
    np.testing.assert_allclose(t[3], [0, 3, 0])  # end site
    np.testing.assert_allclose(t[4], [4.5, 8, 0.25])
    np.testing.assert_allclose(t[5], [5, 2.5, 0])  # Yposition replaces only the Y of OFFSET 5 0 0
    np.testing.assert_allclose(sk.offsets[0], [1, 2, 3])
    _same_rotation(clip.rotations[1, 0], "ZXY", [-170, 80, 100])
    _same_rotation(clip.rotations[1, 5], "ZXY", [-45, 0, 0])
    assert clip.metadata["bvh:channels"] == (
        ("Zrotation", "Xrotation", "Yrotation", "Xposition", "Yposition", "Zposition"),
        ("Xrotation", "Yrotation", "Zrotation"),
        ("Yrotation", "Zrotation", "Xrotation"),
        (),
        ("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation"),
        ("Zrotation", "Yposition"),
    )
    assert clip.metadata["bvh:orders"] == ("ZXY", "XYZ", "YZX", "", "ZYX", "ZXY")
    assert clip.metadata["bvh:frame_time"] == "0.04"
    assert clip.metadata["unit:source"] == "guess"  # BVH stores no unit: the host's guess, said to be one


def test_line_endings_whitespace_bom_and_one_line_agree(fixtures_dir: Path) -> None:
    mixed = conversion.read(fixtures_dir / "bvh_line_endings.bvh")  # CRLF hierarchy, LF motion, blank line
    one = conversion.read(fixtures_dir / "bvh_one_line.bvh")  # BOM, CRLF, every value on one line
    for clip in (mixed, one):
        assert clip.num_frames == 3
        assert clip.fps == 120.0  # Frame Time 0.0083333 snaps to 120 fps
        assert clip.metadata["bvh:frame_time"] == ".0083333"
        np.testing.assert_allclose(clip.skeleton.offsets[1], [0, 7.5, 0])
    np.testing.assert_array_equal(mixed.rotations, one.rotations)
    np.testing.assert_array_equal(mixed.translations, one.translations)
    np.testing.assert_allclose(mixed.translations[1, 0], [1, 10, 0])
    _same_rotation(mixed.rotations[1, 0], "ZYX", [0, 0, 90])
    _same_rotation(mixed.rotations[1, 1], "ZYX", [0, 45, 0])
    _same_rotation(mixed.rotations[2, 1], "ZYX", [0, 0, 90])


def test_frames_mismatch_lenient_warns_and_reads_the_data(fixtures_dir: Path) -> None:
    path = fixtures_dir / "bad" / "frames_mismatch.bvh"
    with pytest.raises(FormatError, match="Frames: says 4 but the motion block holds 3 frames"):
        conversion.read(path)
    with pytest.warns(UserWarning, match=r"frames_mismatch.bvh:17:9: Frames: says 4 but .* holds 3 frames"):
        clip = conversion.read(path, lenient=True)
    assert clip.num_frames == 3


@pytest.mark.parametrize(
    "head, expected",
    [
        (b"HIERARCHY\nROOT Hips", True),
        (b"\xef\xbb\xbfHIERARCHY\r\n", True),
        (b" \r\n\t HIERARCHY", True),
        (b"\n\xef\xbb\xbf HIERARCHY", True),
        (b"hierarchy\n", True),
        (b"ROOT Hips\n{", False),
        (b"", False),
        (b"\x89PNG\r\n\x1a\n", False),
        (b"# HIERARCHY", False),
    ],
)
def test_sniff(head: bytes, expected: bool) -> None:
    assert sniff(head) is expected


def test_format_found_by_content_without_extension(fixtures_dir: Path, tmp_path: Path) -> None:
    src = tmp_path / "motion.txt"
    shutil.copyfile(fixtures_dir / "bvh_mixed_orders.bvh", src)
    clip = conversion.read(src)
    assert clip.skeleton.names[0] == "rig:Hips"


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "x.bvh"
    path.write_text(text)
    return path


def test_end_site_names_stay_unique_and_keywords_can_be_names(tmp_path: Path) -> None:
    text = (
        "HIERARCHY\nROOT root\n{\nOFFSET 0 0 0\nCHANNELS 3 Xrotation Yrotation Zrotation\n"
        "JOINT End\n{\nOFFSET 1 0 0\nCHANNELS 3 Xrotation Yrotation Zrotation\nEnd Site\n{\nOFFSET 1 0 0\n}\n}\n"
        "JOINT End_end\n{\nOFFSET 0 1 0\nCHANNELS 0\n}\n"
        "JOINT Left Hand\n{\nOFFSET 0 0 1\nCHANNELS 1 Zrotation\n}\n"
        "}\nMOTION\nFrames: 1\nFrame Time: 1\n1 2 3 4 5 6 7\n"
    )
    clip = conversion.read(_write(tmp_path, text))
    assert clip.skeleton.names == ("root", "End", "End_end2", "End_end", "Left Hand")
    assert clip.skeleton.is_end.tolist() == [False, False, True, False, False]
    assert clip.metadata["bvh:channels"][3] == ()
    _same_rotation(clip.rotations[0, 4], "ZXY", [7, 0, 0])


def test_several_roots(tmp_path: Path) -> None:
    text = (
        "HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\n}\n"
        "ROOT B\n{\nOFFSET 5 0 0\nCHANNELS 1 Yrotation\n}\nMOTION\nFrames: 2\nFrame Time: 0.5\n1 2 3 10\n4 5 6 20\n"
    )
    clip = conversion.read(_write(tmp_path, text))
    assert clip.skeleton.parents.tolist() == [-1, -1]
    np.testing.assert_allclose(clip.translations[:, 0], [[1, 2, 3], [4, 5, 6]])
    _same_rotation(clip.rotations[1, 1], "YXZ", [20, 0, 0])


def _manifest(shared: Path) -> dict[str, dict[str, str]]:
    rows = {}
    with open(shared / "MANIFEST.tsv", newline="") as fh:
        for row in csv.reader(fh, delimiter="\t"):
            if row and row[0].startswith("bvh/"):
                rows[row[0][4:]] = {"frames": row[5], "frame_time": row[6], "joints": row[7], "notes": row[8]}
    return rows


@pytest.mark.realdata
@pytest.mark.parametrize("path", SHARED_BVH, ids=lambda p: p.name)
def test_every_shared_file_reads_as_the_manifest_says(path: Path, shared_data: Path) -> None:
    entry = _manifest(shared_data)[path.name]
    clip = conversion.read(path)
    sk = clip.skeleton
    joints = ~sk.is_end
    assert clip.num_frames == int(entry["frames"])
    assert int(joints.sum()) == int(entry["joints"])
    assert float(clip.metadata["bvh:frame_time"]) == float(entry["frame_time"].split()[0])
    notes = entry["notes"]
    m = re.search(r"rot orders: ([A-Z/]+)(?: \(mixed\))?; root=([^;]+); end sites=(\d+)", notes)
    assert m, notes
    orders = {o for o, end in zip(clip.metadata["bvh:orders"], sk.is_end) if not end and o}
    assert orders == set(m.group(1).split("/"))
    assert sk.names[0] == m.group(2)
    assert int(sk.is_end.sum()) == int(m.group(3))
    six = re.search(r"(\d+) non-root joints with 6 channels", notes)
    layout = clip.metadata["bvh:channels"]
    non_root_six = sum(1 for j in range(1, sk.num_joints) if len(layout[j]) == 6)
    assert non_root_six == (int(six.group(1)) if six else 0)
    assert np.isfinite(clip.rotations).all() and np.isfinite(clip.translations).all()


def test_old_mac_line_endings(fixtures_dir: Path, tmp_path: Path) -> None:
    data = (fixtures_dir / "bvh_mixed_orders.bvh").read_bytes().replace(b"\n", b"\r")
    path = tmp_path / "cr.bvh"
    path.write_bytes(data)
    clip = conversion.read(path)
    ref = conversion.read(fixtures_dir / "bvh_mixed_orders.bvh")
    np.testing.assert_array_equal(clip.rotations, ref.rotations)
    np.testing.assert_array_equal(clip.translations, ref.translations)


def test_a_joint_called_motion(tmp_path: Path) -> None:
    text = (
        "HIERARCHY\nROOT Motion\n{\n\tOFFSET 0 0 0\n\tCHANNELS 3 Xposition Yposition Zposition\n"
        "\tJOINT MOTION\n\t{\n\t\tOFFSET 0 1 0\n\t\tCHANNELS 1 Xrotation\n\t}\n}\n"
        "MOTION\nFrames: 1\nFrame Time: 0.1\n1 2 3 45\n"
    )
    clip = conversion.read(_write(tmp_path, text))
    assert clip.skeleton.names == ("Motion", "MOTION")
    _same_rotation(clip.rotations[0, 1], "XYZ", [45, 0, 0])
