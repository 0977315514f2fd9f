"""The written file's own playback error (``file_*`` stats): the output read back, aligned, measured."""

from __future__ import annotations

import json
import struct
import warnings
from pathlib import Path

import numpy as np
import pytest

import mocapcompress as mc
from mocapcompress import conversion, kinematics, metrics
from mocapcompress.alignment import align_to
from mocapcompress.model import KeyframedClip, Skeleton
from mocapcompress.orientation import reorient
from mocapcompress.testing import make_clip

ROOT = Path(__file__).resolve().parents[1]
WALK = ROOT / "fixtures" / "walk.bvh"


def _glb_parts(path: Path) -> tuple[dict, bytes]:
    data = path.read_bytes()
    length = struct.unpack("<I", data[12:16])[0]
    return json.loads(data[20:20 + length]), data[20 + length:]


def _moved(kclip: KeyframedClip, order: np.ndarray, up: str, unit: float) -> KeyframedClip:
    """``kclip`` as another file might hold it: joints in ``order``, turned to ``up``, in ``unit`` metres."""
    turned = reorient(kclip, up)
    sk = turned.skeleton
    inverse = np.argsort(order)
    parents = np.array([-1 if p < 0 else inverse[p] for p in sk.parents[order]])
    skeleton = Skeleton([sk.names[i] for i in order], parents, sk.offsets[order])
    k = float(kclip.metadata["unit"]) / unit
    return KeyframedClip(skeleton, kclip.fps, kclip.num_frames, kclip.keys, turned.rotations[:, order],
                         turned.translations[:, order] * k, None, "linear",
                         {**turned.metadata, "unit": unit, "unit:source": "file"})


def _reordered(clip: mc.Clip) -> np.ndarray:
    """A joint order other than the clip's that still lists parents before children (breadth first)."""
    parents = clip.skeleton.parents
    depth = np.zeros(parents.size, int)
    for j, p in enumerate(parents):
        depth[j] = 0 if p < 0 else depth[p] + 1
    return np.lexsort((-np.arange(parents.size), depth))


def test_align_to_undoes_joint_order_up_axis_and_unit():
    clip = make_clip(frames=40, fps=30, seed=4).with_metadata(unit=0.01, **{"unit:source": "file"})
    kclip = clip.keyframed(np.arange(0, 40, 4).tolist() + [39])
    order = _reordered(clip)
    assert not np.array_equal(order, np.arange(order.size))
    back = _moved(kclip, order, "Z", 1.0)
    aligned = align_to(back, clip)
    assert aligned.skeleton.names == clip.skeleton.names
    np.testing.assert_allclose(np.abs(np.sum(aligned.rotations * kclip.rotations, axis=-1)), 1.0, atol=1e-12)
    np.testing.assert_allclose(aligned.translations, kclip.translations, atol=1e-9)
    ref = metrics.Reference(clip)
    expected = metrics.reconstruction_errors(kclip, ref)
    np.testing.assert_allclose(metrics.reconstruction_errors(aligned, ref), expected, atol=1e-9)
    assert expected.max() > 0.01  # the keys drop frames: a real error to agree on


def test_align_to_takes_the_writers_up_axis_and_leaves_a_guessed_unit_alone():
    clip = make_clip(frames=20, fps=30, seed=2).with_metadata(unit=0.01, up_axis="Z", **{"unit:source": "user"})
    kclip = clip.keyframed(np.arange(20))
    # What a BVH reader sees: the values as written, a default up axis and a unit guessed from the figure.
    back = kclip.with_metadata(up_axis="Y", unit=0.0564, **{"unit:source": "guess"})
    aligned = align_to(back, clip, up_axis="Z")
    np.testing.assert_allclose(aligned.translations, kclip.translations, atol=1e-12)
    np.testing.assert_allclose(aligned.rotations, kclip.rotations, atol=1e-12)
    wrong = align_to(back, clip)  # trusting the reader's default turns the figure over
    assert np.abs(wrong.rotations - kclip.rotations).max() > 0.1


def test_align_to_matches_renamed_leaves_by_order_and_refuses_other_figures():
    clip = make_clip(frames=10, fps=30, seed=1)
    kclip = clip.keyframed(np.arange(10))
    sk = clip.skeleton
    leaf = int(np.nonzero(sk.is_end)[0][0])
    names = list(sk.names)
    names[leaf] = names[sk.parents[leaf]] + "_end"  # BVH names a leaf joint's end site after its parent
    renamed = KeyframedClip(Skeleton(names, sk.parents, sk.offsets), clip.fps, 10, kclip.keys, kclip.rotations,
                            kclip.translations, metadata=dict(kclip.metadata))
    np.testing.assert_array_equal(align_to(renamed, clip).rotations, kclip.rotations)
    fewer = KeyframedClip(Skeleton(names[:-1], sk.parents[:-1], sk.offsets[:-1]), clip.fps, 10, kclip.keys,
                          kclip.rotations[:, :-1], kclip.translations[:, :-1], metadata=dict(kclip.metadata))
    with pytest.raises(ValueError, match="the file has no joint"):
        align_to(fewer, clip)
    shorter = clip.keyframed(np.arange(10)).sample()
    with pytest.raises(ValueError, match="plays 9 frames"):
        align_to(mc.Clip(shorter.skeleton, shorter.fps, shorter.rotations[:9], shorter.translations[:9],
                         metadata=shorter.metadata), clip)
    if sk.num_joints > 2:  # joint 2 hung under the root instead of its own parent
        parents = sk.parents.copy()
        moved = int(np.nonzero(parents > 0)[0][0])
        parents[moved] = 0 if parents[moved] != 0 else -1
        other = KeyframedClip(Skeleton(list(sk.names), parents, sk.offsets), clip.fps, 10, kclip.keys, kclip.rotations,
                              kclip.translations, metadata=dict(kclip.metadata))
        with pytest.raises(ValueError, match="another parent"):
            align_to(other, clip)


def _independent_file_error(src: Path, out: Path) -> tuple[float, float]:
    """Mean and max world joint error of ``out`` (a .glb, +Y up, metres) against ``src``, scene units: the
    file's playback through this package's reader, compared in metres without :func:`align_to`."""
    original = mc.read(src)
    back = mc.read(out)
    names = list(back.skeleton.names)
    idx = [names.index(n) for n in original.skeleton.names]
    unit = float(original.metadata["unit"])
    truth = kinematics.world_positions(original) * unit
    played = kinematics.world_positions(back.sample())[:, idx]
    err = np.linalg.norm(played - truth, axis=-1) / unit
    return float(err.mean()), float(err.max())


def test_convert_measures_the_written_glb_and_records_it(tmp_path):
    out = tmp_path / "w.glb"
    done = mc.convert(WALK, out, measure=True)
    stats = done.stats
    assert stats is not None and stats.file_mean_error is not None and stats.file_max_error is not None
    mean, mx = _independent_file_error(WALK, out)
    assert stats.file_mean_error == pytest.approx(mean, rel=1e-6)
    assert stats.file_max_error == pytest.approx(mx, rel=1e-6)
    # The file's rounding is measured, not assumed: it is not the compression's error to the bit.
    assert stats.file_mean_error != stats.mean_error
    assert stats.file_mean_error == pytest.approx(stats.mean_error, rel=0.2)
    doc, data = _glb_parts(out)
    recorded = doc["asset"]["extras"]["compress:stats"]
    assert recorded["file_mean_error"] == pytest.approx(stats.file_mean_error, rel=1e-3)
    assert recorded["file_worst_joint"] == stats.file_worst_joint
    # Written twice, the animation data is the same: only the recorded numbers differ.
    plain = tmp_path / "plain.glb"
    mc.convert(WALK, plain, measure=True, read_back=False)
    plain_doc, plain_data = _glb_parts(plain)
    assert data == plain_data
    assert "file_mean_error" not in plain_doc["asset"]["extras"]["compress:stats"]
    assert plain_doc["animations"] == doc["animations"] and plain_doc["accessors"] == doc["accessors"]


def test_nothing_is_read_back_unless_measured(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(conversion, "_measure_file", lambda *a: calls.append(a))
    done = mc.convert(WALK, tmp_path / "w.glb")
    assert done.stats is None and calls == []
    done = mc.convert(WALK, tmp_path / "w.glb", measure=True, read_back=False)
    assert done.stats is not None and done.stats.file_mean_error is None and calls == []


def test_a_file_that_cannot_be_read_back_keeps_the_compressions_stats_and_says_so(tmp_path, monkeypatch):
    def refuse(*args, **kwargs):
        raise ValueError("the file has no joint 'x'")

    monkeypatch.setattr("mocapcompress.alignment.align_to", refuse)
    out = tmp_path / "w.glb"
    with pytest.warns(UserWarning, match=r"w\.glb: could not read the written file back .*no joint 'x'"):
        done = mc.convert(WALK, out, measure=True)
    assert done.stats is not None and done.stats.file_mean_error is None
    assert out.is_file() and "file_mean_error" not in _glb_parts(out)[0]["asset"]["extras"]["compress:stats"]


def test_the_originals_forward_kinematics_runs_once_for_the_compression_and_the_file(tmp_path, monkeypatch):
    seen = {"frames": 0, "original": None}
    read_with = conversion._read_with

    def reading(reader, path, options):
        clip = read_with(reader, path, options)
        if seen["original"] is None:
            seen["original"] = clip
        return clip

    for name in ("_unscaled", "_scaled"):
        kernel = getattr(kinematics, name)

        def counting(parents, rotations, *rest, _kernel=kernel, **options):
            if seen["original"] is not None and np.may_share_memory(rotations, seen["original"].rotations):
                seen["frames"] += rotations.shape[0]
            return _kernel(parents, rotations, *rest, **options)

        monkeypatch.setattr(kinematics, name, counting)
    monkeypatch.setattr(conversion, "_read_with", reading)
    done = mc.convert(WALK, tmp_path / "w.glb", measure=True)
    assert done.stats is not None and done.stats.file_mean_error is not None
    assert seen["frames"] == seen["original"].num_frames


def test_compress_refuses_a_reference_of_another_clip():
    clip = make_clip(frames=30, fps=30, seed=1)
    other = make_clip(frames=30, fps=30, seed=2)
    with pytest.raises(ValueError, match="reference must be"):
        mc.compress(clip, reference=metrics.Reference(other))
    ref = metrics.Reference(clip)
    _, stats = mc.compress(clip, reference=ref)
    assert "positions" in vars(ref)  # the stages filled the caller's reference
    assert stats.mean_error == mc.compress(clip)[1].mean_error


def test_the_stats_table_and_json_show_the_files_error(tmp_path):
    import io

    from mocapcompress.cli import main

    err = io.StringIO()
    assert main(["convert", str(WALK), str(tmp_path / "w.glb"), "--stats"], io.StringIO(), err) == 0
    row = next(line for line in err.getvalue().splitlines() if line.startswith("file error"))
    assert "the written file, read back" in row and " at frame " in row and "mean " in row
    out = io.StringIO()
    assert main(["convert", str(WALK), str(tmp_path / "w.bvh"), "--stats", "json"], out, io.StringIO()) == 0
    doc = json.loads(out.getvalue())
    # BVH keeps every key's pose to its printed digits: the file plays what the compression chose.
    assert doc["file_mean_error"] == pytest.approx(doc["mean_error"], rel=1e-4)
    assert doc["file_max_error_pct"] == pytest.approx(doc["max_error_pct"], rel=1e-4)


@pytest.mark.realdata
@pytest.mark.parametrize("rel,ext", [("usd/openusd_imagingGL_twoBends.usda", "bvh"),  # Z-up, cm: BVH holds neither
                                     ("usd/CesiumMan.usdz", "glb"), ("asfamc/02_04.amc", "usda"),
                                     ("gltf/Fox.glb", "bvh")])  # BVH renames Fox's two leaf joints
def test_the_file_error_of_real_conversions_is_the_compressions_plus_the_writers(shared_data, tmp_path, rel, ext):
    src = shared_data / rel
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Fox holds three animations; BVH one
        done = mc.convert(src, tmp_path / f"out.{ext}", measure=True)
    stats = done.stats
    assert stats is not None and stats.file_mean_error is not None and stats.file_max_error is not None
    height = stats.body_height
    # Within 0.5% of body height of the compression's error: a wrong unit or up axis is off by far more.
    assert abs(stats.file_mean_error - stats.mean_error) < 0.005 * height
    assert abs(stats.file_max_error - stats.max_error) < 0.02 * height


@pytest.mark.realdata
def test_the_glb_of_a_thinned_clip_records_more_error_than_its_compression(shared_data, tmp_path):
    """05_06: the per-channel keys may cost up to the clip's mean error; the file says what they cost."""
    done = mc.convert(shared_data / "bvh" / "05_06.bvh", tmp_path / "o.glb", measure=True)
    stats = done.stats
    assert stats is not None and stats.file_mean_error is not None
    assert 1.01 * stats.mean_error < stats.file_mean_error < 1.2 * stats.mean_error
    every = mc.convert(shared_data / "bvh" / "05_06.bvh", tmp_path / "e.glb", measure=True,
                       write_options={"channel_tolerance": 0}).stats
    assert every is not None and every.file_mean_error is not None
    assert every.file_mean_error == pytest.approx(every.mean_error, rel=2e-3)  # short rounding only


def test_a_failed_second_write_leaves_the_first_file_and_says_so(tmp_path, monkeypatch):
    from mocapcompress.errors import MocapError

    write = conversion._write
    calls = []

    def second_fails(*args, **kwargs):
        calls.append(args[0])
        if len(calls) == 2:
            raise MocapError(f"{args[0]}: No space left on device")
        return write(*args, **kwargs)

    monkeypatch.setattr(conversion, "_write", second_fails)
    out = tmp_path / "w.glb"
    with pytest.warns(UserWarning, match=r"No space left on device; .*w\.glb records the compression's stats only"):
        done = mc.convert(WALK, out, measure=True)
    assert len(calls) == 2 and done.outputs == (out,)
    assert done.stats is not None and done.stats.file_mean_error is not None  # measured, returned
    recorded = _glb_parts(out)[0]["asset"]["extras"]["compress:stats"]
    assert "file_mean_error" not in recorded and recorded["num_keys"] == done.stats.num_keys
