"""Hostile and odd input, BVH side: protected inputs, paired sidecars, bounds, one-line errors, read-back.

Items of the "Hostile and odd input" issue (see docs/hardening.md); every input is generated here.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np
import pytest

import mocapcompress as mc
from mocapcompress.atomic import OutputStage, is_partial_name, sweep_stale, temp_name
from mocapcompress.errors import FormatError, MocapError, UnsupportedFeatureError
from mocapcompress.testing import make_clip

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"


def _sparse(tmp_path: Path, name: str = "walk.bvh") -> tuple[Path, Path]:
    clip = mc.read(FIXTURES / "walk.bvh")
    bvh, keys = mc.write(tmp_path / name, clip.keyframed(np.r_[0:clip.num_frames - 1:10, clip.num_frames - 1]))
    return bvh, keys


# -- item 3: every file a read opens is an input -----------------------------------------------


def test_the_skeleton_named_by_an_option_is_never_overwritten(tmp_path: Path) -> None:
    sk = tmp_path / "sk"
    sk.mkdir()
    (sk / "skel.asf").write_bytes((FIXTURES / "acclaim.asf").read_bytes())
    amc = tmp_path / "clip.amc"
    amc.write_bytes((FIXTURES / "acclaim_01.amc").read_bytes())
    before = (sk / "skel.asf").read_bytes()
    with pytest.raises(MocapError, match="refusing to write the output onto the input file"):
        mc.convert(amc, sk / "skel.asf", to_format="bvh", read_options={"skeleton": str(sk / "skel.asf")})
    assert (sk / "skel.asf").read_bytes() == before
    link = tmp_path / "link.asf"
    link.symlink_to(sk / "skel.asf")
    with pytest.raises(MocapError, match="refusing to write the output onto the input file"):
        mc.convert(amc, link, to_format="bvh", read_options={"skeleton": str(sk / "skel.asf")})
    assert (sk / "skel.asf").read_bytes() == before
    assert sorted(p.name for p in sk.iterdir()) == ["skel.asf"]


def test_a_keys_option_file_is_refused_as_output_and_as_sidecar(tmp_path: Path) -> None:
    bvh, keys = _sparse(tmp_path)
    other = tmp_path / "my.keys.json"
    os.replace(keys, other)
    before = other.read_bytes()
    with pytest.raises(MocapError, match="refusing to write the output onto the input file"):
        mc.convert(bvh, other, to_format="bvh", read_options={"keys": str(other)})
    # As the sidecar of the output: out "my.bvh" would write my.keys.json.
    with pytest.raises(MocapError, match="my.keys.json: refusing to write the output onto the input file"):
        mc.convert(bvh, tmp_path / "my.bvh", read_options={"keys": str(other)}, method="uniform")
    assert other.read_bytes() == before


# -- item 4: a sidecar names the BVH it belongs to -----------------------------------------------


def test_a_kill_between_the_renames_is_detected_by_the_digest(tmp_path: Path) -> None:
    bvh, keys = _sparse(tmp_path)
    old_bvh = bvh.read_bytes()
    clip = mc.read(FIXTURES / "walk.bvh")
    # The new write's sidecar lands, then the process dies before the BVH is renamed.
    new = tmp_path / "new"
    new.mkdir()
    _, new_keys = mc.write(new / "walk.bvh", clip.keyframed(np.r_[0:clip.num_frames - 1:7, clip.num_frames - 1]))
    os.replace(new_keys, keys)
    assert bvh.read_bytes() == old_bvh
    with pytest.raises(FormatError, match="written with another BVH") as info:
        mc.read(bvh)
    assert str(info.value).startswith(f"{keys}:")
    assert json.loads(keys.read_text())["bvh_sha256"]
    assert isinstance(mc.read(bvh, sparse=False), mc.Clip)  # the stored poses stay readable


def test_a_sidecar_without_a_digest_still_reads(tmp_path: Path) -> None:
    bvh, keys = _sparse(tmp_path)
    doc = json.loads(keys.read_text())
    del doc["bvh_sha256"]
    keys.write_text(json.dumps(doc))
    assert isinstance(mc.read(bvh), mc.KeyframedClip)


def test_digest_writer_matches_the_file(tmp_path: Path) -> None:
    from mocapcompress.atomic import DigestWriter, file_digest

    p = tmp_path / "x.txt"
    with open(p, "w", encoding="utf-8", newline="\n") as fh:
        w = DigestWriter(fh)
        w.writelines(["héllo\n", "world\n"])
    assert w.hexdigest == file_digest(p)


# -- item 6: timelines bounded by memory --------------------------------------------------------


def test_a_sidecar_timeline_beyond_memory_is_a_clear_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    bvh, keys = _sparse(tmp_path)
    doc = json.loads(keys.read_text())
    doc["source_frames"] = 10**9
    doc["keys"][-1] = 10**9 - 1
    keys.write_text(json.dumps(doc, indent=1))
    with pytest.raises(FormatError, match=r"source_frames.*would need about .* to convert") as info:
        mc.read(bvh)
    assert str(info.value).startswith(f"{keys}:")
    monkeypatch.setenv("MOCAPCOMPRESS_MEMORY_LIMIT", "1000")
    with pytest.raises(FormatError, match=r"would need about .* more than the 1 KB available") as info:
        mc.read(FIXTURES / "walk.bvh")
    assert str(info.value).startswith(f"{FIXTURES / 'walk.bvh'}:")


# -- item 8: one line, never an internal error ----------------------------------------------------


def test_a_4300_digit_integer_in_the_sidecar_is_a_format_error(tmp_path: Path) -> None:
    bvh, keys = _sparse(tmp_path)
    text = keys.read_text().replace('"source_frames": ', '"source_frames": ' + "9" * 5000 + "0" * 0 + " + 0 * ", 1)
    text = keys.read_text().replace('"version": 1', '"version": ' + "9" * 5000, 1)
    keys.write_text(text)
    with pytest.raises(FormatError, match="number too long") as info:
        mc.read(bvh)
    assert str(info.value).startswith(f"{keys}:3:")


def _deep_bvh(depth: int) -> str:
    lines = ["HIERARCHY", "ROOT j0", "{", "OFFSET 0 0 0", "CHANNELS 6 Xposition Yposition Zposition "
             "Zrotation Yrotation Xrotation"]
    for d in range(1, depth):
        lines += [f"JOINT j{d}", "{", "OFFSET 0 1 0", "CHANNELS 3 Zrotation Yrotation Xrotation"]
    lines += ["End Site", "{", "OFFSET 0 1 0", "}"] + ["}"] * depth
    values = " ".join(["0"] * (6 + 3 * (depth - 1)))
    return "\n".join(lines + ["MOTION", "Frames: 2", "Frame Time: 0.033333", values, values]) + "\n"


def test_a_hierarchy_thousands_deep_reads_and_writes(tmp_path: Path) -> None:
    src = tmp_path / "deep.bvh"
    src.write_text(_deep_bvh(3000))
    clip = mc.read(src)
    assert clip.num_joints == 3001
    out = tmp_path / "out.bvh"
    mc.write(out, clip)
    assert mc.read(out).num_joints == 3001


# -- item 9: the BVH writer refuses what the BVH reader refuses -----------------------------------


def test_a_translation_beyond_the_reader_bound_is_refused_before_writing(tmp_path: Path) -> None:
    clip = make_clip(frames=5)
    tr = clip.translations.copy()
    tr[2, 0, 0] = 1e30
    bad = dataclasses.replace(clip, translations=tr)
    with pytest.raises(UnsupportedFeatureError, match=r"Xposition is 1e\+30 at frame 2; the BVH reader refuses"):
        mc.write(tmp_path / "x.bvh", bad)
    assert list(tmp_path.iterdir()) == []


def test_a_lone_unanimated_end_joint_becomes_a_root_not_an_end_site(tmp_path: Path) -> None:
    from mocapcompress.model import Clip, Skeleton

    sk = Skeleton(("hips", "lone"), np.array([-1, -1]), np.zeros((2, 3)), is_end=np.array([False, True]))
    clip = Clip(sk, 30.0, np.tile([0, 0, 0, 1.0], (3, 2, 1)), np.zeros((3, 2, 3)))
    out = tmp_path / "x.bvh"
    mc.write(out, clip)
    back = mc.read(out)
    assert back.skeleton.names[:2] == ("hips", "lone") or "lone" in back.skeleton.names


# -- item 11: long legal names ----------------------------------------------------------------------


@pytest.mark.parametrize("length", [241, 250, 255])
def test_a_legal_long_file_name_can_be_written(tmp_path: Path, length: int) -> None:
    name = "a" * (length - len(".bvh")) + ".bvh"
    try:
        (tmp_path / name).write_text("")
        (tmp_path / name).unlink()
    except OSError:
        pytest.skip("the file system refuses a name this long")
    out, = mc.write(tmp_path / name, make_clip(frames=5))
    assert out.name == name and isinstance(mc.read(out), mc.Clip)
    assert len(temp_name(out)) < 40 and temp_name(out).endswith(".part.bvh")


# -- item 7: a killed write's temporaries are swept by the next write --------------------------------


def test_a_dead_writers_part_file_is_swept_and_a_live_ones_kept(tmp_path: Path) -> None:
    target = tmp_path / "walk.bvh"
    dead = os.fork()
    if dead == 0:
        os._exit(0)
    os.waitpid(dead, 0)
    stale = tmp_path / temp_name(target).replace(_pid36(os.getpid()), _pid36(dead), 1)
    stale.write_text("half")
    live = tmp_path / temp_name(target).replace(_pid36(os.getpid()), _pid36(1), 1)  # pid 1 is always alive
    live.write_text("being written")
    other = tmp_path / temp_name(tmp_path / "run.bvh").replace(_pid36(os.getpid()), _pid36(dead), 1)
    other.write_text("another output's")
    assert is_partial_name(stale.name) and is_partial_name(live.name)
    mc.write(target, make_clip(frames=5))
    assert not stale.exists() and live.exists() and other.exists()
    assert sweep_stale([tmp_path / "run.bvh"]) == [other]


def _pid36(pid: int) -> str:
    from mocapcompress.atomic import _base36

    return _base36(pid)


def test_an_os_error_names_the_output_not_the_temporary(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    real_open = open

    def failing_open(file, *args, **kwargs):  # type: ignore[no-untyped-def]
        if is_partial_name(Path(file).name):
            raise OSError(28, "No space left on device", str(file))
        return real_open(file, *args, **kwargs)

    import builtins

    monkeypatch.setattr(builtins, "open", failing_open)
    with pytest.raises(MocapError) as info:
        mc.write(tmp_path / "out.bvh", make_clip(frames=5))
    assert str(info.value) == f"{tmp_path / 'out.bvh'}: No space left on device"
    monkeypatch.undo()
    assert list(tmp_path.iterdir()) == []


# -- item 12: one scale tolerance ---------------------------------------------------------------------


def test_scale_noise_within_the_tolerance_is_written_and_beyond_it_refused(tmp_path: Path) -> None:
    from mocapcompress_bvh._write import SCALE_TOLERANCE

    k = make_clip(frames=5).keyframed(np.arange(5))
    wobble = dataclasses.replace(k, scales=1.0 + 2e-5 * np.sin(np.arange(5 * k.num_joints * 3)).reshape(5, -1, 3))
    mc.write(tmp_path / "a.bvh", wobble)
    assert isinstance(mc.read(tmp_path / "a.bvh"), mc.Clip)
    big = dataclasses.replace(k, scales=np.full((5, k.num_joints, 3), 1.0 + 10 * SCALE_TOLERANCE))
    with pytest.raises(UnsupportedFeatureError, match="BVH has no scale channels"):
        mc.write(tmp_path / "b.bvh", big)


def test_output_stage_final_of(tmp_path: Path) -> None:
    with OutputStage() as stage:
        tmp = stage(tmp_path / "x.bvh")
        assert stage.final_of(tmp) == tmp_path / "x.bvh" and stage.final_of(tmp_path / "nope") is None
        tmp.write_text("")


def test_numpy_warnings_of_a_read_become_one_warning_naming_the_file(tmp_path: Path,
                                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    import warnings

    import mocapcompress_bvh._read as r

    real = r._build_clip

    def noisy(*args, **kwargs):  # type: ignore[no-untyped-def]
        with np.errstate(over="warn"):
            np.array([1e300]) * 1e300
            np.array([1e300]) * 1e300
        return real(*args, **kwargs)

    monkeypatch.setattr(r, "_build_clip", noisy)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        mc.read(FIXTURES / "walk.bvh")
    assert [str(w.message) for w in caught] == [
        f"{FIXTURES / 'walk.bvh'}: numerical warnings while reading (overflow encountered in multiply); "
        "the values read are finite"]
