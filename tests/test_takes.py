"""The host's side of several animations, keyed inputs and up axes, through a plugin of the test's own.

The plugin's reader reads a ``.takes`` file (JSON: one seed per animation, a
flag for keyed output and an up axis) and lists its animations; its writers
record what they were handed: ``.many`` takes several animations, ``.one``
holds one, ``.yup`` declares a fixed +Y up axis.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from test_plugins import make_distribution  # tests/test_plugins.py

import mocapcompress as mc
from mocapcompress import kinematics
from mocapcompress.cli import main
from mocapcompress.orientation import reorient
from mocapcompress.testing import make_clip

PLUGIN = """
    import json
    from pathlib import Path
    import numpy as np
    from mocapcompress import Option, Reader, Writer, hookimpl
    from mocapcompress.errors import FormatError
    from mocapcompress.testing import make_clip
    from mocapcompress.orientation import reorient

    def _spec(path):
        return json.loads(Path(path).read_text())

    def _names(path, **options):
        return [t["name"] for t in _spec(path)["takes"]]

    def _read(path, animation="", keyed=False):
        spec = _spec(path)
        takes = spec["takes"]
        i = int(animation) if animation else 0
        if i >= len(takes):
            raise FormatError(f"{path}: no animation {i}")
        clip = make_clip(frames=90, fps=30, seed=takes[i]["seed"]).with_metadata(
            animation=takes[i]["name"], unit=0.01)
        if spec.get("up") == "Z":
            clip = reorient(clip, "Z")
        if keyed or spec.get("keyed"):
            return clip.keyframed(np.arange(clip.num_frames))
        return clip

    def _record(path, kclip, others, stage):
        out = []
        for k in (kclip, *others):
            out.append({"name": k.metadata.get("animation"), "keys": k.keys.tolist(), "frames": k.num_frames,
                        "up": k.metadata.get("up_axis", "Y"), "root_rotation": k.rotations[0, 0].tolist(),
                        "root_translation": k.translations[0, 0].tolist()})
        stage(path).write_text(json.dumps(out))

    def _many(path, kclip, *, stage, others=()):
        _record(path, kclip, others, stage)

    def _one(path, kclip, *, stage):
        _record(path, kclip, (), stage)

    @hookimpl
    def mocap_readers():
        return [Reader(name="takes", extensions=(".takes",), read=_read, animations=_names,
                       options={"animation": Option(str, "", "index"), "keyed": Option(bool, False, "keys")})]

    @hookimpl
    def mocap_writers():
        return [Writer(name="many", extensions=(".many",), write=_many, many_animations=True),
                Writer(name="one", extensions=(".one",), write=_one),
                Writer(name="yup", extensions=(".yup",), write=_one, up_axis="Y")]
"""


@pytest.fixture
def takes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    site = tmp_path / "site"
    site.mkdir()
    monkeypatch.syspath_prepend(str(site))
    make_distribution(site, "takesplugin", "takesplugin_mod", PLUGIN)
    src = tmp_path / "three.takes"
    src.write_text(json.dumps({"takes": [{"name": "Survey", "seed": 1}, {"name": "Walk", "seed": 2},
                                         {"name": "Run", "seed": 3}]}))
    return src


def test_every_animation_is_compressed_on_its_own_for_a_writer_that_holds_several(takes: Path) -> None:
    out = takes.with_suffix(".many")
    done = mc.convert(takes, out, measure=True)
    written = json.loads(out.read_text())
    assert [w["name"] for w in written] == ["Survey", "Walk", "Run"]
    assert [name for name, _ in done.animations] == ["Survey", "Walk", "Run"]
    assert [w.name for w in done.written] == ["Survey", "Walk", "Run"]
    for w, (_, stats), known, seed in zip(written, done.animations, done.written, (1, 2, 3), strict=True):
        assert stats is not None and stats.num_keys == len(w["keys"]) < w["frames"] == 90
        assert known.method == stats.method and known.num_keys == stats.num_keys  # known without measuring too
        # each is its own compression: the keys are what compressing that animation alone gives
        alone, _ = mc.compress(make_clip(frames=90, fps=30, seed=seed).with_metadata(unit=0.01))
        assert w["keys"] == alone.keys.tolist()
    assert done.stats is done.animations[0][1]


def test_a_writer_of_one_animation_gets_the_first_and_a_warning_naming_the_others(takes: Path) -> None:
    out = takes.with_suffix(".one")
    with pytest.warns(UserWarning, match=r"3 animations \('Survey', 'Walk', 'Run'\).*-o animation=NAME"):
        done = mc.convert(takes, out)
    assert [w["name"] for w in json.loads(out.read_text())] == ["Survey"] and done.animations == ()


def test_the_animation_option_picks_one_and_does_not_warn(takes: Path) -> None:
    out = takes.with_suffix(".many")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        mc.convert(takes, out, read_options={"animation": "1"})
    assert [w["name"] for w in json.loads(out.read_text())] == ["Walk"]


def test_cli_convert_warns_on_one_line_and_writes_the_first(takes: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = takes.with_suffix(".one")
    assert main(["convert", str(takes), str(out)]) == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "3 animations" in err and "Walk" in err
    assert json.loads(out.read_text())[0]["name"] == "Survey"


def test_keys_on_every_frame_are_a_dense_input_and_get_compressed(takes: Path) -> None:
    out = takes.with_suffix(".many")
    done = mc.convert(takes, out, read_options={"animation": "0", "keyed": True})
    (w,) = json.loads(out.read_text())
    assert done.written[0].method == "saliency" and len(w["keys"]) == done.written[0].num_keys < 90


def test_a_fixed_up_axis_writer_gets_the_clip_turned_at_its_roots(takes: Path) -> None:
    spec = json.loads(takes.read_text())
    takes.write_text(json.dumps({**spec, "up": "Z"}))
    out = takes.with_suffix(".yup")
    mc.convert(takes, out, read_options={"animation": "0"}, fit=False)  # keys hold the original poses
    (w,) = json.loads(out.read_text())
    assert w["up"] == "Y"
    # Turning a Z-up clip back to Y-up gives the original Y-up clip's root at the first frame (a key).
    upright = make_clip(frames=90, fps=30, seed=1)
    np.testing.assert_allclose(w["root_translation"], upright.translations[0, 0], atol=1e-9)
    q = np.asarray(w["root_rotation"])
    assert abs(abs(np.dot(q, upright.rotations[0, 0])) - 1) < 1e-6  # the same rotation (either sign)
    # A writer without a fixed axis gets the clip as it stands: still Z-up.
    plain = takes.with_suffix(".one")
    mc.convert(takes, plain, read_options={"animation": "0"})
    assert json.loads(plain.read_text())[0]["up"] == "Z"


def test_reorient_keeps_the_motion_and_turns_the_world() -> None:
    clip = make_clip(frames=30, seed=4)
    z = reorient(clip, "Z")
    assert z.metadata["up_axis"] == "Z" and reorient(z, "Z") is z
    p, q = kinematics.world_positions(clip), kinematics.world_positions(z)
    # Y-up (x, y, z) is Z-up (x, -z, y): the height along Y becomes the height along Z.
    np.testing.assert_allclose(q, np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1), atol=1e-9)
    np.testing.assert_allclose(kinematics.world_positions(reorient(z, "Y")), p, atol=1e-9)
    np.testing.assert_array_equal(z.rotations[:, 1:], clip.rotations[:, 1:])  # below the roots nothing changes


def _keyed(keys: list[int], **metadata: object) -> mc.KeyframedClip:
    clip = make_clip(frames=keys[-1] + 1, seed=5)
    return clip.keyframed(keys, **metadata)


@pytest.mark.parametrize("keys, chosen", [
    (list(range(30)), False),                      # every frame: a dense clip stored as keys
    (list(range(0, 30, 5)) + [29], False),         # every 5th frame, a shorter last step: a lower sampling rate
    ([0, 5, 10, 15, 20, 25, 30, 35, 40, 64, 69, 74, 79], False),  # mostly one step, with a hole (Fox's Run)
    ([0, 7, 9, 30, 31, 52, 60], True),             # uneven: chosen keys
    ([0, 40], True),                               # two keys far apart
    ([0, 1], False),                               # a two-frame clip
])
def test_keys_that_are_samples_are_told_from_chosen_ones(keys: list[int], chosen: bool) -> None:
    from mocapcompress.conversion import is_a_compression

    assert is_a_compression(_keyed(keys)) is chosen
    # A file this tool wrote says it is a compression, however its keys are spaced.
    assert is_a_compression(_keyed(keys, **{"compress:method": "uniform"})) is True


@pytest.mark.parametrize("suffix", [".usda", ".glb", ".bvh"])
def test_a_compression_this_tool_wrote_keeps_its_keys_in_the_next_conversion(tmp_path: Path, suffix: str) -> None:
    pytest.importorskip("pxr" if suffix == ".usda" else "pygltflib" if suffix == ".glb" else "numpy")
    walk = Path(__file__).resolve().parents[1] / "fixtures" / "walk.bvh"
    first = tmp_path / f"uniform{suffix}"
    mc.convert(walk, first, method="uniform", ratio=0.1)  # evenly spaced keys, which alone would read as samples
    kept = mc.read(first)
    assert isinstance(kept, mc.KeyframedClip) and kept.metadata.get("compress:method") == "uniform"
    again = mc.convert(first, tmp_path / "again.usda")
    assert again.stats is None  # passed through, not compressed a second time
    assert np.array_equal(mc.read(tmp_path / "again.usda").keys, kept.keys)


def test_an_up_axis_no_format_knows_is_one_error_naming_the_output(tmp_path: Path) -> None:
    pytest.importorskip("pygltflib")
    with pytest.raises(mc.MocapError, match=r"x\.glb: up axis 'X' is not one of Y, Z"):
        mc.write(tmp_path / "x.glb", make_clip(frames=5).with_metadata(up_axis="X"))
    assert list(tmp_path.iterdir()) == []


def test_info_names_the_animations_and_the_one_it_describes(takes: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", str(takes)]) == 0
    out = capsys.readouterr().out
    assert "animation 'Survey' of 3: 'Survey', 'Walk', 'Run' (choose with -o animation=NAME)" in out
    assert main(["info", str(takes), "-o", "animation=2"]) == 0
    assert "animation 'Run' of 3" in capsys.readouterr().out


def test_verbose_convert_says_what_became_of_each_animation(takes: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["convert", "-v", str(takes), str(takes.with_suffix(".many"))]) == 0
    err = capsys.readouterr().err
    for name in ("Survey", "Walk", "Run"):
        assert f"animation {name!r}: compressed with saliency: " in err
