"""convert/batch --frames, --skip-rest-pose and --stats [json]: on fixtures and on the shared files."""

from __future__ import annotations

import io
import json
import warnings
from pathlib import Path

import pytest

import mocapcompress as mc
from mocapcompress import conversion
from mocapcompress.cli import main
from mocapcompress.metrics import measure
from mocapcompress.model import KeyframedClip
from mocapcompress.testing import make_clip
from mocapcompress.trim import trim

ROOT = Path(__file__).resolve().parents[1]
WALK = ROOT / "fixtures" / "walk.bvh"
AMC = ROOT / "fixtures" / "acclaim_01.amc"


def run(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    code = main(list(argv), out, err)
    return code, out.getvalue(), err.getvalue()


def read(path: Path, **options: object) -> mc.Clip | KeyframedClip:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # some shared files warn on purpose
        return conversion.read(path, **options)


def stats_json(*argv: str) -> dict:
    code, out, err = run("convert", *argv, "--stats", "json")
    assert code == 0, err
    return json.loads(out)  # one object, nothing else on stdout


# --- --frames ---------------------------------------------------------------------------------


def test_frames_cut_the_output(tmp_path: Path) -> None:
    out = tmp_path / "w.bvh"
    doc = stats_json(str(WALK), str(out), "--frames", "20:99", "--ratio", "0.1")
    back = read(out)
    assert back.num_frames == 80 and doc["frames"] == 80 and doc["first_frame"] == 20
    assert doc["source_frames"] == read(WALK).num_frames and doc["rest_pose_dropped"] is None
    assert back.fps == pytest.approx(read(WALK).fps)


@pytest.mark.parametrize("frames, says", [
    ("50:10", "frames 50:10: START is after END; the clip has 180 frames (0:179)"),
    ("0:180", "frames 0:180 are outside the clip: the clip has 180 frames (0:179)"),
    ("-5:10", "frames -5:10 are outside the clip: the clip has 180 frames (0:179)"),
])
def test_frames_the_clip_does_not_have_are_one_line_exit_1_nothing_written(tmp_path: Path, frames: str,
                                                                          says: str) -> None:
    code, out, err = run("convert", str(WALK), str(tmp_path / "w.glb"), f"--frames={frames}", "--stats", "json")
    assert code == 1 and out == ""
    assert err == f"mocapcompress: error: {WALK}: {says}\n"
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("frames", ["10-20", "ten:20", "10:", "5"])
def test_frames_that_are_no_range_are_usage_errors(tmp_path: Path, frames: str) -> None:
    code, out, err = run("convert", str(WALK), str(tmp_path / "w.glb"), "--frames", frames)
    assert code == 2 and out == ""
    assert err.splitlines()[-1] == f"mocapcompress: error: argument --frames: {frames!r} must look like START:END " \
                                   f"(frame numbers)"
    assert list(tmp_path.iterdir()) == []


# --- --skip-rest-pose -------------------------------------------------------------------------


def _with_rest_pose(path: Path) -> Path:
    """A clip whose frame 0 is its skeleton's rest pose, as the CMU BVH conversions have it."""
    import numpy as np

    clip = make_clip(frames=120, fps=60.0)
    rest = np.broadcast_to(clip.skeleton.rest_rotations, (1, clip.num_joints, 4))
    mc.write(path, mc.Clip(clip.skeleton, clip.fps, np.concatenate([rest, clip.rotations]),
                           np.concatenate([clip.translations[:1], clip.translations]), metadata=clip.metadata))
    return path


def test_skip_rest_pose_drops_it_and_says_so(tmp_path: Path) -> None:
    src = _with_rest_pose(tmp_path / "t.bvh")
    code, out, err = run("convert", str(src), str(tmp_path / "o.bvh"), "--skip-rest-pose")
    assert code == 0 and out == ""
    assert err.startswith(f"mocapcompress: {src}: frame 0 is a rest pose (") and err.endswith(": dropped\n")
    assert read(tmp_path / "o.bvh").num_frames == 120


def test_skip_rest_pose_says_when_there_is_none(tmp_path: Path) -> None:
    code, out, err = run("convert", str(WALK), str(tmp_path / "o.bvh"), "--skip-rest-pose")
    assert code == 0 and err.count("\n") == 1
    assert err.startswith(f"mocapcompress: {WALK}: frame 0 is") and err.endswith("nothing dropped\n")
    assert read(tmp_path / "o.bvh").num_frames == read(WALK).num_frames


def test_quiet_skip_rest_pose_says_nothing(tmp_path: Path) -> None:
    code, out, err = run("-q", "convert", str(WALK), str(tmp_path / "o.bvh"), "--skip-rest-pose")
    assert code == 0 and err == ""


def test_skip_rest_pose_and_frames_together_count_source_frames(tmp_path: Path) -> None:
    src = _with_rest_pose(tmp_path / "t.bvh")
    doc = stats_json(str(src), str(tmp_path / "o.glb"), "--skip-rest-pose", "--frames", "0:59")
    assert (doc["frames"], doc["first_frame"], doc["rest_pose_dropped"]) == (59, 1, True)
    code, out, err = run("convert", str(src), str(tmp_path / "p.glb"), "--skip-rest-pose", "--frames", "0:0")
    assert code == 1 and "frames 0:0 hold only the rest pose" in err and err.count("\n") == 1
    assert not (tmp_path / "p.glb").exists()


@pytest.mark.realdata
def test_skip_rest_pose_on_the_cmu_bvh_matches_the_amc(shared_data: Path, tmp_path: Path) -> None:
    src = shared_data / "bvh/01_01.bvh"
    code, out, err = run("convert", str(src), str(tmp_path / "o.glb"), "--skip-rest-pose", "--stats", "json")
    assert code == 0, err
    assert err.startswith(f"mocapcompress: {src}: frame 0 is a rest pose") and err.endswith(": dropped\n")
    doc = json.loads(out)
    amc = read(shared_data / "asfamc/01_01.amc")
    assert doc["frames"] == amc.num_frames == 2751 and doc["rest_pose_dropped"] is True and doc["first_frame"] == 1


@pytest.mark.realdata
@pytest.mark.parametrize("rel", ["bvh/02_01.bvh", "bvh/131_01.bvh", "asfamc/02_01.amc"])
def test_skip_rest_pose_keeps_files_without_one(shared_data: Path, tmp_path: Path, rel: str) -> None:
    code, out, err = run("convert", str(shared_data / rel), str(tmp_path / "o.usda"), "--skip-rest-pose",
                         "--stats", "json", "--ratio", "0.05")
    assert code == 0, err
    assert err.splitlines()[-1].endswith("nothing dropped")
    doc = json.loads(out)
    assert doc["rest_pose_dropped"] is False and doc["frames"] == read(shared_data / rel).num_frames


# --- --stats json -----------------------------------------------------------------------------

TOP_KEYS = ["schema", "input", "output", "writer", "files", "bytes", "every_frame_bytes", "bytes_percent"]
ANIMATION_KEYS = [
    "name", "method", "compressed", "keys", "frames", "key_percent", "fps", "first_frame", "source_frames",
    "rest_pose_dropped", "unit", "unit_source", "error_unit", "mean_error", "rms_error", "max_error",
    "max_error_frame", "max_error_joint", "mean_error_pct", "max_error_pct", "mean_angle_error_deg",
    "max_angle_error_deg", "max_angle_error_joint", "foot_contacts", "max_foot_slide",
    "file_mean_error", "file_max_error", "file_max_error_frame", "file_max_error_joint", "file_mean_error_pct",
    "file_max_error_pct",
]


def test_stats_json_keys_are_the_documented_ones(tmp_path: Path) -> None:
    doc = stats_json(str(WALK), str(tmp_path / "w.glb"), "--ratio", "0.1")
    assert list(doc) == TOP_KEYS + ANIMATION_KEYS + ["animations"]
    assert [list(a) for a in doc["animations"]] == [ANIMATION_KEYS]
    assert doc["schema"] == 1 and doc["writer"] == "gltf"
    code, helptext, _ = run("convert", "--help")
    for key in [*TOP_KEYS, *ANIMATION_KEYS, "animations"]:
        assert key in helptext, key


@pytest.mark.realdata
@pytest.mark.parametrize("rel", ["bvh/02_01.bvh", "bvh/05_06.bvh"])
def test_stats_json_agrees_with_the_metrics_of_the_written_file(shared_data: Path, tmp_path: Path, rel: str) -> None:
    """Measured again here: the source (cut the same way) against the sparse BVH read back from disk."""
    src, out = shared_data / rel, tmp_path / "o.bvh"
    doc = stats_json(str(src), str(out), "--ratio", "0.05", "--frames", "10:300")
    original = trim(read(src), frames=(10, 300))
    written = read(out)
    assert isinstance(written, KeyframedClip)
    mine = measure(original, written, "check")
    assert (doc["keys"], doc["frames"]) == (written.num_keys, 291) == (mine.num_keys, mine.num_frames)
    assert doc["fps"] == pytest.approx(original.fps)
    assert doc["unit"] == pytest.approx(original.metadata["unit"]) and doc["unit_source"] == "guess"
    assert doc["error_unit"] == "cm"
    assert doc["mean_error"] == pytest.approx(mine.mean_error_cm, rel=1e-5)
    assert doc["max_error"] == pytest.approx(mine.max_error_cm, rel=1e-5)
    assert (doc["max_error_frame"], doc["max_error_joint"]) == (mine.worst_frame, mine.worst_joint)
    assert doc["files"] == [str(out), str(tmp_path / "o.keys.json")]
    assert doc["bytes"] == out.stat().st_size + (tmp_path / "o.keys.json").stat().st_size
    mc.write(tmp_path / "every.bvh", original)  # every frame a key: a plain dense BVH
    assert doc["every_frame_bytes"] == (tmp_path / "every.bvh").stat().st_size
    assert doc["bytes_percent"] == pytest.approx(100 * doc["bytes"] / doc["every_frame_bytes"])


def test_stats_json_with_a_file_unit_is_in_cm_without_a_guess(tmp_path: Path) -> None:
    doc = stats_json(str(AMC), str(tmp_path / "a.glb"), "--ratio", "0.2")
    clip = read(AMC)
    assert doc["unit_source"] == "file" and doc["unit"] == pytest.approx(clip.metadata["unit"])
    assert doc["error_unit"] == "cm"
    assert doc["max_error"] == pytest.approx(100 * doc["unit"] * doc["max_error_pct"] / 100 * _height(clip), rel=1e-6)


def _height(clip: mc.Clip | KeyframedClip) -> float:
    from mocapcompress.metrics import Reference

    return Reference(clip if isinstance(clip, mc.Clip) else clip.sample()).body_height


def test_stats_json_of_a_sparse_input_kept_as_is(tmp_path: Path) -> None:
    sparse = tmp_path / "s.bvh"
    assert run("convert", str(WALK), str(sparse), "--ratio", "0.1")[0] == 0
    keys = read(sparse)
    assert isinstance(keys, KeyframedClip)
    doc = stats_json(str(sparse), str(tmp_path / "again.bvh"))
    assert doc["compressed"] is False and doc["method"] == "saliency"  # the keys' own method, from the sidecar
    assert (doc["keys"], doc["frames"]) == (keys.num_keys, keys.num_frames)
    assert doc["max_error"] == pytest.approx(0.0, abs=1e-6)  # the keys against their own playback


@pytest.mark.realdata
def test_stats_json_has_one_entry_per_animation(shared_data: Path, tmp_path: Path) -> None:
    src = shared_data / "gltf/Fox.glb"
    doc = stats_json(str(src), str(tmp_path / "fox.usda"))
    assert [a["name"] for a in doc["animations"]] == ["Survey", "Walk", "Run"]
    assert doc["name"] == "Survey" and doc["keys"] == doc["animations"][0]["keys"]
    for a in doc["animations"]:
        clip = read(src, animation=a["name"])
        assert a["frames"] == clip.num_frames and a["unit_source"] == "file" and a["error_unit"] == "cm"


def test_stats_text_says_the_same_in_words(tmp_path: Path) -> None:
    out = tmp_path / "w.glb"
    code, stdout, err = run("convert", str(WALK), str(out), "--ratio", "0.1", "--frames", "10:109", "--stats")
    assert code == 0 and stdout == ""
    doc = stats_json(str(WALK), str(tmp_path / "v.glb"), "--ratio", "0.1", "--frames", "10:109")
    rows = dict(line.split(None, 1) if not line.startswith(("mean", "max", "rms", "angle", "rest", "foot"))
                else (" ".join(line.split()[:2]), line.split(None, 2)[2]) for line in err.splitlines())
    assert rows["keys"].startswith(f"{doc['keys']} of 100 frames")
    assert rows["frames"] == f"100 at {doc['fps']:g} fps (source frames 10..109 of 180)"
    guessed = " (unit guessed)" if doc["unit_source"] == "guess" else ""
    assert rows["max error"].startswith(f"{doc['max_error']:.3g} cm{guessed}, ")
    assert f"at frame {doc['max_error_frame']} (source frame {doc['max_error_frame'] + 10}), " \
           f"joint {doc['max_error_joint']}" in rows["max error"]
    assert rows["size"].endswith("the same output takes with every frame a key")
    assert "of the input" not in err


@pytest.mark.realdata
def test_stats_text_says_when_the_unit_is_guessed(shared_data: Path, tmp_path: Path) -> None:
    code, _, err = run("convert", str(shared_data / "bvh/02_01.bvh"), str(tmp_path / "o.glb"), "--stats")
    assert code == 0 and "cm (unit guessed)" in err and "guessed from the figure's height" in err
    code, _, err = run("convert", str(shared_data / "asfamc/02_01.amc"), str(tmp_path / "p.glb"), "--stats")
    assert code == 0 and " cm, " in err and "unit guessed" not in err and "stored in the file" in err


def test_bare_stats_is_still_text_and_json_is_refused_elsewhere(tmp_path: Path) -> None:
    code, out, err = run("convert", str(WALK), str(tmp_path / "w.bvh"), "--stats")
    assert code == 0 and out == "" and err.startswith("method ")
    code, out, err = run("convert", str(WALK), str(tmp_path / "x.bvh"), "--stats", "yaml")
    assert code == 2 and "invalid choice: 'yaml'" in err and not (tmp_path / "x.bvh").exists()


# --- batch ------------------------------------------------------------------------------------


def _library(folder: Path) -> Path:
    folder.mkdir()
    _with_rest_pose(folder / "rest.bvh")
    mc.write(folder / "plain.bvh", make_clip(frames=90, fps=60.0, seed=3))
    mc.write(folder / "short.bvh", make_clip(frames=20, fps=60.0, seed=4))
    return folder


def test_batch_applies_frames_and_rest_pose_per_file(tmp_path: Path) -> None:
    lib = _library(tmp_path / "lib")
    code, out, err = run("batch", str(lib), "--out", str(tmp_path / "out"), "--to", "bvh", "-j", "1",
                         "--frames", "0:49", "--skip-rest-pose", "--progress", "log",
                         "--report", str(tmp_path / "r.json"))
    assert code == 1  # short.bvh has 20 frames only
    results = {Path(r["src"]).name: r for r in json.loads((tmp_path / "r.json").read_text())["results"]}
    assert results["rest.bvh"]["frames"] == 49 and results["rest.bvh"]["first_frame"] == 1
    assert results["rest.bvh"]["rest_pose_dropped"] is True
    assert results["plain.bvh"]["frames"] == 50 and results["plain.bvh"]["rest_pose_dropped"] is False
    assert results["short.bvh"]["status"] == "failed"
    # named like every error about one file: by its path, once
    assert results["short.bvh"]["error"] == (f"{lib / 'short.bvh'}: frames 0:49 are outside the clip: "
                                             "the clip has 20 frames (0:19)")
    assert f"{lib / 'short.bvh'}: {lib / 'short.bvh'}" not in err and "short.bvh: short.bvh" not in err
    assert not (tmp_path / "out" / "short.bvh").exists()
    assert read(tmp_path / "out" / "rest.bvh").num_frames == 49
    assert "rest pose dropped" in err and f"{lib / 'short.bvh'}: frames 0:49 are outside the clip" in err
    for r in results.values():
        if r["status"] == "ok":
            assert r["bytes"] == sum(Path(p).stat().st_size for p in r["outputs"])
            assert r["error_unit"] == "cm" and r["max_error_joint"] and r["max_error_frame"] is not None


def test_batch_resume_redoes_a_file_when_the_frames_change(tmp_path: Path) -> None:
    lib = tmp_path / "lib"
    lib.mkdir()
    mc.write(lib / "a.bvh", make_clip(frames=90, fps=60.0))
    out = tmp_path / "out"

    def once(*extra: str) -> str:
        code, _, err = run("batch", str(lib), "--out", str(out), "--to", "bvh", "-j", "1", "--resume",
                           "--progress", "log", *extra)
        assert code == 0, err
        return err.splitlines()[0]

    assert " ok " in once()
    assert " skipped " in once()  # the same settings as the first run: done
    assert " ok " in once("--frames", "0:39")
    assert read(out / "a.bvh").num_frames == 40
    assert " skipped " in once("--frames", "0:39")
    assert " ok " in once("--frames", "0:39", "--skip-rest-pose")
    assert " ok " in once()  # back to every frame
    assert read(out / "a.bvh").num_frames == 90


def test_batch_frames_that_are_no_range_are_usage_errors(tmp_path: Path) -> None:
    lib = _library(tmp_path / "lib")
    code, out, err = run("batch", str(lib), "--out", str(tmp_path / "out"), "--to", "bvh", "--frames", "1..5")
    assert code == 2 and err.splitlines()[-1].endswith("'1..5' must look like START:END (frame numbers)")
    assert not (tmp_path / "out").exists()


@pytest.mark.realdata
def test_batch_skip_rest_pose_on_shared_files(shared_data: Path, tmp_path: Path) -> None:
    files = [shared_data / "bvh" / n for n in ("01_01.bvh", "02_01_daz.bvh", "02_01.bvh")]
    code, out, err = run("batch", *map(str, files), "--out", str(tmp_path / "out"), "--to", "glb", "-j", "1",
                         "--skip-rest-pose", "--frames", "0:200", "--report", str(tmp_path / "r.json"), "-q")
    assert code == 0, err
    results = {Path(r["src"]).name: r for r in json.loads((tmp_path / "r.json").read_text())["results"]}
    assert {n: (r["rest_pose_dropped"], r["first_frame"], r["frames"]) for n, r in results.items()} == {
        "01_01.bvh": (True, 1, 200), "02_01_daz.bvh": (True, 1, 200), "02_01.bvh": (False, 0, 201)}


@pytest.mark.parametrize("position", ["first", "between"])
def test_bare_stats_before_the_files_does_not_swallow_one(tmp_path: Path, position: str) -> None:
    out = tmp_path / "w.glb"
    argv = ["--stats", str(WALK), str(out)] if position == "first" else [str(WALK), "--stats", str(out)]
    code, stdout, err = run("convert", *argv)
    assert code == 0 and stdout == "" and err.startswith("method ") and out.exists()
    code, stdout, _ = run("convert", "--stats", "json", str(WALK), str(tmp_path / "x.glb"))
    assert code == 0 and json.loads(stdout)["keys"] > 0
