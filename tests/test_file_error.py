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
from mocapcompress import rotations as rot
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


@pytest.mark.parametrize("source_up,file_up", [("Y", "Z"), ("Z", "Y"), ("Y", "Y")])
def test_align_to_undoes_joint_order_up_axis_and_unit(source_up, file_up):
    clip = make_clip(frames=40, fps=30, seed=4).with_metadata(unit=0.01, up_axis=source_up,
                                                             **{"unit:source": "file"})
    kclip = clip.keyframed(np.arange(0, 40, 4).tolist() + [39])
    order = _reordered(clip)
    assert not np.array_equal(order, np.arange(order.size))
    back = _moved(kclip, order, file_up, 1.0)
    ref = metrics.Reference(clip)
    expected = metrics.reconstruction_errors(kclip, ref)
    assert expected.max() > 0.01  # the keys drop frames: a real error to agree on
    # What the file says of its frame is not read: a BVH reader assumes +Y and guesses a unit.
    for told in (dict(back.metadata), {**back.metadata, "up_axis": "Y", "unit": 0.0564, "unit:source": "guess"},
                 {**back.metadata, "up_axis": "Z", "unit": 1.0}):
        aligned = align_to(back.with_metadata(**told), clip)
        assert aligned.skeleton.names == clip.skeleton.names
        np.testing.assert_allclose(np.abs(np.sum(aligned.rotations * kclip.rotations, axis=-1)), 1.0, atol=1e-12)
        np.testing.assert_allclose(aligned.translations, kclip.translations, atol=1e-9)
        np.testing.assert_allclose(metrics.reconstruction_errors(aligned, ref), expected, atol=1e-9)


def test_align_to_matches_a_renamed_leaf_under_its_parent_and_refuses_other_figures():
    clip = make_clip(frames=10, fps=30, seed=1)
    kclip = clip.keyframed(np.arange(10))
    order = _reordered(clip)  # not depth first: matching by position in the list would fail
    moved = _moved(kclip, order, "Y", float(clip.metadata.get("unit", 1.0)))
    sk = moved.skeleton
    leaf = max(j for j in range(sk.num_joints) if j not in sk.parents)  # a joint without children
    names = list(sk.names)
    names[leaf] = names[sk.parents[leaf]] + "_end"  # BVH names a leaf joint's end site after its parent
    renamed = KeyframedClip(Skeleton(names, sk.parents, sk.offsets), clip.fps, 10, moved.keys, moved.rotations,
                            moved.translations, metadata=dict(moved.metadata))
    np.testing.assert_allclose(align_to(renamed, clip).rotations, kclip.rotations, atol=1e-12)
    keep = [j for j in range(sk.num_joints) if j != leaf]  # the leaf gone: nothing to match it with
    fewer = KeyframedClip(Skeleton([names[j] for j in keep], np.array([keep.index(p) if p >= 0 else -1
                                                                       for p in sk.parents[keep]]),
                                   sk.offsets[keep]), clip.fps, 10, moved.keys, moved.rotations[:, keep],
                          moved.translations[:, keep], metadata=dict(moved.metadata))
    with pytest.raises(ValueError, match="the file has no joint"):
        align_to(fewer, clip)
    shorter = kclip.sample()
    with pytest.raises(ValueError, match="plays 9 frames"):
        align_to(mc.Clip(shorter.skeleton, shorter.fps, shorter.rotations[:9], shorter.translations[:9],
                         metadata=shorter.metadata), clip)
    parents = clip.skeleton.parents.copy()
    hung = int(np.nonzero(parents > 0)[0][0])  # a joint hung under the root instead of its own parent
    parents[hung] = 0
    other = KeyframedClip(Skeleton(list(clip.skeleton.names), parents, clip.skeleton.offsets), clip.fps, 10,
                          kclip.keys, kclip.rotations, kclip.translations, metadata=dict(kclip.metadata))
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


def _two_takes(tmp_path: Path) -> Path:
    """A .glb holding two animations of one skeleton, of different lengths, written by this package."""
    walk = mc.read(WALK)
    first = walk.keyframed(np.arange(walk.num_frames))
    half = mc.Clip(walk.skeleton, walk.fps, walk.rotations[: walk.num_frames // 2],
                   walk.translations[: walk.num_frames // 2], metadata={**walk.metadata, "animation": "half"})
    second = half.keyframed(np.arange(half.num_frames))
    path = tmp_path / "two.glb"
    conversion._write(path, first.with_metadata(animation="whole"), None, (), {}, (second,))
    return path


def test_each_animation_of_a_file_is_read_back_by_its_index(tmp_path):
    src = _two_takes(tmp_path)
    done = mc.convert(src, tmp_path / "out.glb", method="saliency", measure=True)
    assert [name for name, _ in done.animations] == ["whole", "half"]
    for _, stats in done.animations:
        assert stats is not None and stats.file_mean_error is not None and stats.file_max_error is not None
        assert abs(stats.file_mean_error - stats.mean_error) < 0.005 * stats.body_height
    whole, half = (s for _, s in done.animations)
    assert whole.num_frames != half.num_frames  # reading the first animation twice could not pass


def test_a_reader_that_cannot_pick_each_animation_leaves_the_stats_and_says_so(tmp_path):
    src = _two_takes(tmp_path)
    out = tmp_path / "out.usda"
    with pytest.warns(UserWarning, match=r"out\.usda: its reader cannot pick each of its 2 animations"):
        done = mc.convert(src, out, method="saliency", measure=True)
    assert out.is_file() and all(s is not None and s.file_mean_error is None for _, s in done.animations)


@pytest.mark.parametrize("dst,options", [("w.usda", {"up_axis": "Z"}), ("w.usda", {"meters_per_unit": 0.01}),
                                         ("w.glb", {"unit_scale": 0.01})])
def test_write_options_that_turn_or_relabel_the_figure_do_not_fool_the_measurement(tmp_path, dst, options):
    done = mc.convert(WALK, tmp_path / dst, measure=True, write_options=options)
    stats = done.stats
    assert stats is not None and stats.file_mean_error is not None and stats.file_max_error is not None
    assert abs(stats.file_mean_error - stats.mean_error) < 0.002 * stats.body_height
    assert abs(stats.file_max_error - stats.max_error) < 0.01 * stats.body_height


def test_any_failure_of_the_read_back_is_a_warning_not_a_failed_conversion(tmp_path, monkeypatch):
    def broken(*args, **kwargs):
        raise IndexError("index 40 is out of bounds")

    monkeypatch.setattr(metrics, "with_file_errors", broken)
    out = tmp_path / "w.glb"
    with pytest.warns(UserWarning, match=r"w\.glb: could not read the written file back .*index 40"):
        done = mc.convert(WALK, out, measure=True)
    assert out.is_file() and done.stats is not None and done.stats.file_mean_error is None


def test_align_to_takes_the_scale_from_the_root_or_the_units_when_no_bone_has_a_length():
    sk = Skeleton(["root", "tip"], np.array([-1, 0]), np.zeros((2, 3)))
    rng = np.random.default_rng(3)
    q = rot.normalize(rng.normal(size=(5, 2, 4)))
    t = np.zeros((5, 2, 3))
    t[:, 0] = rng.normal(size=(5, 3))  # the root moves; the tip sits on it (a zero-length bone)
    like = mc.Clip(sk, 30.0, q, t, metadata={"unit": 0.01, "unit:source": "file"})
    k = like.keyframed(np.arange(5))
    back = KeyframedClip(sk, 30.0, 5, k.keys, q, t * 0.01, metadata={"unit": 1.0, "unit:source": "file"})
    np.testing.assert_allclose(align_to(back, like).translations, t, atol=1e-12)  # from the root's move
    late = t.copy()
    late[0] = 0.0  # every joint at the origin at the first key: no length to take the scale from
    start = mc.Clip(sk, 30.0, q, late, metadata={"unit": 0.01, "unit:source": "file"})
    aligned = align_to(KeyframedClip(sk, 30.0, 5, k.keys, q, late * 0.01,
                                     metadata={"unit": 1.0, "unit:source": "file"}), start)
    np.testing.assert_allclose(aligned.translations, late, atol=1e-12)  # the units the clips record: 100


def test_align_to_finds_the_turn_of_a_figure_whose_first_pose_does_not_show_it():
    """A lone root at the origin, or every joint on one point at the first key: the positions fit every
    turn equally, the roots' rotations only the right one."""
    rng = np.random.default_rng(5)
    lone = Skeleton(["root"], np.array([-1]), np.zeros((1, 3)))
    q = rot.normalize(rng.normal(size=(6, 1, 4)))
    t = np.cumsum(rng.normal(size=(6, 1, 3)), axis=0)
    t[0] = 0.0
    clip = make_clip(frames=6, fps=30, seed=9)
    folded = mc.Clip(clip.skeleton, 30.0, clip.rotations, np.zeros_like(clip.translations) + t[:, :1] * [[1, 1, 1]],
                     metadata={"unit": 0.01, "unit:source": "file"})
    for like in (mc.Clip(lone, 30.0, q, t, metadata={"unit": 0.01, "unit:source": "file"}), folded):
        for source_up, file_up in (("Z", "Y"), ("Y", "Z")):
            original = like.with_metadata(up_axis=source_up)
            written = reorient(original.keyframed(np.arange(6)), file_up)
            back = written.with_metadata(up_axis="Y", unit=0.0564, **{"unit:source": "guess"})  # a reader's guesses
            aligned = align_to(back, original)
            np.testing.assert_allclose(np.abs(np.sum(aligned.rotations * original.rotations, axis=-1)), 1.0,
                                       atol=1e-12)
            np.testing.assert_allclose(aligned.translations, original.translations, atol=1e-9)


def test_a_root_only_z_up_clip_written_to_glb_measures_as_its_compression(tmp_path):
    rng = np.random.default_rng(2)
    lone = Skeleton(["root"], np.array([-1]), np.zeros((1, 3)))
    q = rot.normalize(np.array([0.0, 0.0, 0.0, 1.0]) + 0.05 * np.cumsum(rng.normal(size=(60, 1, 4)), axis=0))
    t = np.cumsum(rng.normal(size=(60, 1, 3)), axis=0)
    t[0] = 0.0  # at the origin at the first frame: no position to tell the turn by
    src = tmp_path / "lone.usda"
    mc.write(src, mc.Clip(lone, 30.0, q, t, metadata={"unit": 0.01, "unit:source": "user", "up_axis": "Z"}))
    done = mc.convert(src, tmp_path / "lone.glb", method="saliency", ratio=0.1, measure=True)
    stats = done.stats
    assert stats is not None and stats.file_mean_error is not None and stats.mean_error > 0
    assert stats.file_mean_error == pytest.approx(stats.mean_error, rel=0.05)


def test_the_file_is_read_back_by_the_writers_format_whatever_its_name(tmp_path):
    out = tmp_path / "walk.bvh"  # written as USD (--to usd): the name would pick the BVH reader
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        done = mc.convert(WALK, out, to_format="usd", measure=True)
    stats = done.stats
    assert stats is not None and stats.file_mean_error is not None
    assert stats.file_mean_error == pytest.approx(stats.mean_error, rel=1e-3)


@pytest.mark.parametrize("dst,writes", [("w.usda", 1), ("w.glb", 2), ("w.bvh", 2)])
def test_only_a_format_that_records_stats_is_written_again(tmp_path, monkeypatch, dst, writes):
    """USD records no stats (``records_stats=False``): its file is measured but not written twice, which
    would give the same file; glTF and the sparse BVH's sidecar record the file's own error."""
    calls = []
    real = conversion._write
    monkeypatch.setattr(conversion, "_write", lambda *a, **k: calls.append(a[0]) or real(*a, **k))
    done = mc.convert(WALK, tmp_path / dst, measure=True)
    assert done.stats is not None and done.stats.file_mean_error is not None
    assert len(calls) == writes
