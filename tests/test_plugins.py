"""The plugin host: entry-point discovery, isolation of broken plugins, clashes, blocking."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import mocapcompress as mc
from mocapcompress.cli import main
from mocapcompress.errors import PluginError
from mocapcompress.host import manager as plugins
from mocapcompress.host.registry import get_registry

ROOT = Path(__file__).resolve().parents[1]


def make_distribution(site: Path, dist: str, module: str, source: str, ep_name: str | None = None) -> None:
    """Lay out an installed distribution (module + dist-info with an entry point) under ``site``."""
    (site / f"{module}.py").write_text(textwrap.dedent(source))
    info = site / f"{dist}-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(f"[mocapcompress]\n{ep_name or dist} = {module}\n")


WRITER_PLUGIN = """
    from mocapcompress import Writer, hookimpl

    def _write(path, kclip, *, stage):
        stage(path).write_text(str(kclip.num_keys))

    @hookimpl
    def mocap_writers():
        return [Writer(name="{name}", extensions=(".{ext}",), write=_write)]
"""


@pytest.fixture
def site(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    d = tmp_path / "site"
    d.mkdir()
    monkeypatch.syspath_prepend(str(d))
    return d


def test_entry_point_plugin_is_loaded_and_writes(site: Path, tmp_path: Path) -> None:
    make_distribution(site, "countwriter", "countwriter_mod", WRITER_PLUGIN.format(name="count", ext="count"))
    reg = get_registry()
    assert reg.writers["count"].plugin == "countwriter"
    out = tmp_path / "x.count"
    mc.write(out, _clip())
    assert out.read_text() == "7"


def _clip():
    from mocapcompress.testing import make_clip

    return make_clip(frames=7)


def test_duplicate_format_names_name_both_plugins(site: Path) -> None:
    make_distribution(site, "dupa", "dupa_mod", WRITER_PLUGIN.format(name="dup", ext="d1"))
    make_distribution(site, "dupb", "dupb_mod", WRITER_PLUGIN.format(name="dup", ext="d2"))
    with pytest.raises(PluginError) as info:
        get_registry()
    assert "'dup'" in str(info.value)
    assert "'dupa'" in str(info.value) and "'dupb'" in str(info.value)


def test_plugin_that_fails_to_import_is_reported_and_others_keep_working(site: Path) -> None:
    make_distribution(site, "broken", "broken_mod", "raise RuntimeError('boom at import')\n")
    make_distribution(site, "fine", "fine_mod", WRITER_PLUGIN.format(name="fine", ext="fine"))
    failures = plugins.plugin_failures()
    assert [(f.name, f.error) for f in failures] == [("broken", "RuntimeError: boom at import")]
    reg = get_registry()
    assert "fine" in reg.writers
    assert "none" in reg.compressors  # the host's own compressors are unaffected
    assert {"bvh", "amc", "gltf", "usd"} <= set(reg.readers)  # and so are the built-in formats


def test_plugins_command_lists_failures(site: Path, capsys: pytest.CaptureFixture[str]) -> None:
    make_distribution(site, "broken", "broken_mod", "import no_such_module_xyz\n")
    assert main(["plugins"]) == 0
    out = capsys.readouterr().out
    assert "broken" in out and "FAILED" in out and "no_such_module_xyz" in out
    assert get_registry().compressors["saliency"].plugin in out  # the host's compressors are listed too


def test_disable_env_blocks_plugin(site: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # a module name no other test imports, so "never imported" is observable
    make_distribution(site, "countwriter", "blockedwriter_mod", WRITER_PLUGIN.format(name="count", ext="count"))
    monkeypatch.setenv(plugins.DISABLE_ENV, " other, countwriter ")
    plugins.reset()
    assert "count" not in get_registry().writers
    pm = plugins.get_plugin_manager()
    assert pm.is_blocked("countwriter")
    assert "countwriter" not in {name for name, plugin in pm.list_name_plugin() if plugin is not None}
    assert "blockedwriter_mod" not in sys.modules  # blocked before import, not unregistered after


def test_disabling_one_duplicate_resolves_the_clash(site: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    make_distribution(site, "dupa", "dupa_mod", WRITER_PLUGIN.format(name="dup", ext="d1"))
    make_distribution(site, "dupb", "dupb_mod", WRITER_PLUGIN.format(name="dup", ext="d2"))
    monkeypatch.setenv(plugins.DISABLE_ENV, "dupa")
    plugins.reset()
    assert get_registry().writers["dup"].plugin == "dupb"


def test_unknown_writer_option_is_an_error(site: Path, tmp_path: Path) -> None:
    make_distribution(site, "countwriter", "countwriter_mod", WRITER_PLUGIN.format(name="count", ext="count"))
    with pytest.raises(mc.OptionError, match="unknown option colour"):
        mc.write(tmp_path / "x.count", _clip(), colour="red")
    assert not (tmp_path / "x.count").exists()


def test_example_plugin_installs_through_packaging(tmp_path: Path) -> None:
    """Build and install examples/mocapcompress-jsonpose for real, then use it from a fresh process."""
    target = tmp_path / "site"
    example = ROOT / "examples" / "mocapcompress-jsonpose"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
         "--target", str(target), str(example)],
        check=True,
        cwd=tmp_path,
    )
    assert list(target.glob("mocapcompress_jsonpose-*.dist-info/entry_points.txt"))
    env = {**os.environ, "PYTHONPATH": str(target)}
    formats = subprocess.run(
        [sys.executable, "-m", "mocapcompress", "formats"], env=env, capture_output=True, text=True, check=True
    ).stdout
    assert "jsonpose" in formats and ".poses.json" in formats

    script = textwrap.dedent(
        f"""
        import json, mocapcompress as mc
        from mocapcompress.testing import make_clip
        clip = make_clip(frames=12)
        mc.write({str(tmp_path / 'a.poses.json')!r}, clip.keyframed([0, 5, 11]))
        doc = json.load(open({str(tmp_path / 'a.poses.json')!r}))
        print(doc["format"], [k["frame"] for k in doc["keys"]], len(doc["joints"]))
        """
    )
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True).stdout
    assert out.split() == ["mocapcompress-jsonpose", "[0,", "5,", "11]", str(make_clip_joints())]

    # and through the CLI, as a user would: BVH in, the plugin's format out, with its own option
    poses = tmp_path / "walk.poses.json"
    subprocess.run([sys.executable, "-m", "mocapcompress", "convert", str(ROOT / "fixtures" / "walk.bvh"),
                    str(poses), "-o", "indent=2"], env=env, check=True, cwd=tmp_path)
    doc = json.loads(poses.read_text())
    assert doc["num_frames"] == 180 and doc["keys"][0]["frame"] == 0 and doc["keys"][-1]["frame"] == 179
    assert poses.read_text().startswith('{\n  "format"')  # indent=2 reached the plugin

    # the plugin's reader, and its name and version as the host lists them
    info = subprocess.run([sys.executable, "-m", "mocapcompress", "info", str(poses)], env=env, capture_output=True,
                          text=True, check=True).stdout
    assert "frames    180" in info and "keys      " in info
    listing = subprocess.run([sys.executable, "-m", "mocapcompress", "plugins"], env=env, capture_output=True,
                             text=True, check=True).stdout
    row = next(line for line in listing.splitlines() if line.startswith("mocapcompress-jsonpose "))
    assert "mocapcompress-jsonpose 0.1.0" in row and row.rstrip().endswith("mocap_readers, mocap_writers")


def make_clip_joints() -> int:
    from mocapcompress.testing import make_skeleton

    return make_skeleton().num_joints


RAISING_HOOK = """
    from mocapcompress import hookimpl

    @hookimpl
    def mocap_readers():
        raise RuntimeError("hook exploded")
"""


def test_plugin_whose_hook_raises_is_reported_and_built_ins_keep_working(
    site: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    make_distribution(site, "badhook", "badhook_mod", RAISING_HOOK)
    reg = get_registry()
    assert "bvh" in reg.readers and "bvh" in reg.writers  # the built-in formats are untouched
    out = tmp_path / "walk.bvh"
    assert main(["convert", str(ROOT / "fixtures" / "walk.bvh"), str(out)]) == 0 and out.exists()
    assert main(["plugins"]) == 0
    listing = capsys.readouterr().out
    assert "badhook" in listing and "FAILED (mocap_readers): RuntimeError: hook exploded" in listing


def test_two_plugins_claiming_one_extension_is_an_error_naming_both(site: Path, tmp_path: Path) -> None:
    make_distribution(site, "shadow", "shadow_mod", WRITER_PLUGIN.format(name="shadowbvh", ext="bvh"))
    with pytest.raises(mc.UnknownFormatError) as info:
        mc.write(tmp_path / "x.bvh", _clip())
    message = str(info.value)
    assert "extension .bvh is claimed by" in message and "'shadowbvh'" in message and "'bvh'" in message
    assert not (tmp_path / "x.bvh").exists()
    mc.write(tmp_path / "x.bvh", _clip(), format="bvh")  # an explicit choice still works
    assert (tmp_path / "x.bvh").exists()


def test_formats_lists_the_providing_plugin(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["formats"]) == 0
    rows = {line.split()[0]: line.split() for line in capsys.readouterr().out.splitlines() if line.startswith("  ")}
    assert "mocapcompress-bvh" in rows["bvh"] and ".bvh" in rows["bvh"]
    assert "mocapcompress-gltf" in rows["gltf"] and ".glb" in rows["gltf"]
    assert get_registry().compressors["saliency"].plugin in rows["saliency"]


def test_plugins_lists_versions_and_hooks(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plugins"]) == 0
    rows = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()}
    compressors = get_registry().compressors["saliency"].plugin
    for name, hooks in (("mocapcompress-bvh", "mocap_readers, mocap_writers"),
                        ("mocapcompress-asfamc", "mocap_readers"), (compressors, "mocap_compressors")):
        assert f"mocapcompress {mc.__version__}" in rows[name] and rows[name].rstrip().endswith(hooks), rows[name]


# ----------------------------------------------------------------------------------------------
# A misspelt hook: pm.check_pending() after loading


MISSPELT_HOOK = """
    from mocapcompress import Reader, Writer, hookimpl

    def _write(path, kclip, *, stage):
        stage(path).write_text("x")

    @hookimpl
    def mocap_reader():  # misspelt: the hook is mocap_readers
        return []

    @hookimpl
    def mocap_writers():
        return [Writer(name="typo", extensions=(".typo",), write=_write)]
"""


def test_plugin_with_a_misspelt_hook_fails_like_an_import_failure(
    site: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    make_distribution(site, "typo-dist", "typo_mod", MISSPELT_HOOK, ep_name="typo")
    make_distribution(site, "fine", "fine_mod", WRITER_PLUGIN.format(name="fine", ext="fine"))
    [failure] = plugins.plugin_failures()
    assert (failure.name, failure.value) == ("typo", "typo_mod")
    # names the entry point and the distribution, and what was meant
    assert failure.error.startswith("PluginError: plugin typo (typo-dist 1.0) implements unknown hook 'mocap_reader'")
    assert "did you mean 'mocap_readers'?" in failure.error
    reg = get_registry()
    assert "typo" not in reg.writers  # the whole plugin is out, its correct hook too
    assert "typo" not in {info.name for info in plugins.plugin_infos()}
    assert "fine" in reg.writers and "bvh" in reg.readers and "saliency" in reg.compressors
    assert main(["plugins"]) == 0
    assert "typo                         FAILED (typo_mod): PluginError: plugin typo" in capsys.readouterr().out


def test_asking_for_a_format_a_broken_plugin_would_give_says_so(site: Path) -> None:
    make_distribution(site, "typo-dist", "typo_mod", MISSPELT_HOOK, ep_name="typo")
    with pytest.raises(mc.UnknownFormatError, match=r"'typo'.*plugin 'typo' failed to load or raised"):
        get_registry().writer_for(None, "typo")


def test_reset_gives_a_new_manager_and_registry(site: Path) -> None:
    before = get_registry()
    assert get_registry() is before  # built once per manager
    make_distribution(site, "late", "late_mod", WRITER_PLUGIN.format(name="late", ext="late"))
    assert "late" not in get_registry().writers  # installed after loading: not seen until reset
    plugins.reset()
    assert get_registry() is not before and "late" in get_registry().writers


# ----------------------------------------------------------------------------------------------
# A bug inside a plugin's reader, writer or compressor is reported against the plugin


BUGGY_PLUGIN = """
    from mocapcompress import Compressor, FormatError, Reader, Writer, hookimpl

    def _read(path, *, mode):
        if mode == "format":
            raise FormatError("bad header", path, 1, 1)
        if mode == "os":
            raise PermissionError(13, "Permission denied", str(path))
        if mode == "none":
            return None
        raise ValueError("could not broadcast (3,) into (4,)")

    def _write(path, kclip, *, stage):
        stage(path).write_text("partial")
        return 1 / 0

    def _select(clip, *, mode):
        if mode == "value":
            raise ValueError("mode must be sane")
        return {}["missing"]

    @hookimpl
    def mocap_readers():
        return [Reader(name="buggy", extensions=(".buggy",), read=_read,
                       options={"mode": __import__("mocapcompress").Option(str, "bug", "")})]

    @hookimpl
    def mocap_writers():
        return [Writer(name="buggy", extensions=(".buggy",), write=_write)]

    @hookimpl
    def mocap_compressors():
        return [Compressor(name="buggy", select=_select,
                           options={"mode": __import__("mocapcompress").Option(str, "bug", "")})]
"""


@pytest.fixture
def buggy(site: Path, tmp_path: Path) -> Path:
    """The buggy plugin installed as distribution ``buggy-dist`` 1.0, entry point ``buggy``; a file it reads."""
    make_distribution(site, "buggy-dist", "buggy_mod", BUGGY_PLUGIN, ep_name="buggy")
    path = tmp_path / "in.buggy"
    path.write_text("anything")
    return path


def test_a_reader_bug_is_a_plugin_error_naming_plugin_and_version(buggy: Path) -> None:
    with pytest.raises(PluginError) as info:
        mc.read(buggy)
    assert str(info.value) == "plugin buggy (buggy-dist 1.0): ValueError: could not broadcast (3,) into (4,)"
    assert isinstance(info.value.__cause__, ValueError)  # chained: --traceback shows where it happened
    assert get_registry().readers["buggy"].label == "buggy (buggy-dist 1.0)"


def test_errors_a_reader_raises_on_purpose_are_not_blamed_on_the_plugin(buggy: Path) -> None:
    with pytest.raises(mc.FormatError) as info:
        mc.read(buggy, mode="format")
    assert str(info.value) == f"{buggy}:1:1: bad header" and not isinstance(info.value, PluginError)
    with pytest.raises(mc.MocapError) as oserr:
        mc.read(buggy, mode="os")
    assert str(oserr.value) == f"{buggy}: Permission denied" and not isinstance(oserr.value, PluginError)


def test_a_reader_returning_no_clip_is_a_plugin_error(buggy: Path) -> None:
    with pytest.raises(PluginError, match=r"^plugin buggy \(buggy-dist 1.0\): reader 'buggy' returned NoneType, "
                                          r"not Clip or KeyframedClip$"):
        mc.read(buggy, mode="none")


def test_a_writer_bug_is_a_plugin_error_and_leaves_no_file(buggy: Path, tmp_path: Path) -> None:
    out = tmp_path / "out.buggy"
    with pytest.raises(PluginError, match=r"^plugin buggy \(buggy-dist 1.0\): ZeroDivisionError: division by zero$"):
        mc.write(out, _clip())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.buggy", "site"]


def test_cli_prints_a_plugin_bug_in_one_line_and_the_traceback_on_request(
    buggy: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["info", str(buggy)]) == 1
    err = capsys.readouterr().err
    assert err == ("mocapcompress: error: plugin buggy (buggy-dist 1.0): "
                   "ValueError: could not broadcast (3,) into (4,)\n")
    assert main(["info", "--traceback", str(buggy)]) == 1
    err = capsys.readouterr().err
    assert "buggy_mod.py" in err and 'raise ValueError("could not broadcast' in err  # the plugin's own frame
    assert "The above exception was the direct cause" in err


def test_a_compressor_bug_is_a_plugin_error_but_a_rejected_option_stays_an_option_error(buggy: Path) -> None:
    clip = _clip()
    with pytest.raises(PluginError, match=r"^plugin buggy \(buggy-dist 1.0\): KeyError: 'missing'$"):
        mc.compress(clip, "buggy")
    with pytest.raises(mc.OptionError, match="compressor 'buggy': mode must be sane"):
        mc.compress(clip, "buggy", mode="value")


def test_a_bug_in_a_built_in_plugin_names_it_with_the_host_version(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    import mocapcompress_bvh

    def broken_read(path, **options):
        raise IndexError("index 3 is out of bounds")

    monkeypatch.setattr(mocapcompress_bvh, "read_bvh", broken_read)
    plugins.reset()  # the hook hands out read_bvh when the registry is built
    with pytest.raises(PluginError) as info:
        mc.read(ROOT / "fixtures" / "walk.bvh")
    assert str(info.value) == f"plugin mocapcompress-bvh {mc.__version__}: IndexError: index 3 is out of bounds"


# ----------------------------------------------------------------------------------------------
# --to takes a writer name or one of its extensions


@pytest.mark.parametrize("given", ["gltf", "glb", ".glb", "GLB", ".GLTF"])
def test_writer_for_takes_a_name_or_an_extension(given: str) -> None:
    provided = get_registry().writer_for("ignored.bvh", given)
    assert provided.item.name == "gltf" and provided.plugin == "mocapcompress-gltf"


def test_writer_for_an_extension_two_writers_claim_names_both(site: Path) -> None:
    make_distribution(site, "one", "one_mod", WRITER_PLUGIN.format(name="one", ext="both"))
    make_distribution(site, "two", "two_mod", WRITER_PLUGIN.format(name="two", ext="both"))
    with pytest.raises(mc.UnknownFormatError) as info:
        get_registry().writer_for(None, "BOTH")
    assert str(info.value) == ("extension .both is claimed by 'one' (plugin 'one') and 'two' (plugin 'two'); "
                               "choose one by its writer name with --to")
    assert get_registry().writer_for(None, "two").item.name == "two"  # a name still picks one
    # and a writer name wins over another writer's extension: --to bvh stays the BVH writer
    make_distribution(site, "shadow", "shadow_mod", WRITER_PLUGIN.format(name="shadowbvh", ext="bvh"))
    plugins.reset()
    assert get_registry().writer_for(None, "bvh").item.name == "bvh"


def test_writer_for_an_unknown_name_lists_names_and_extensions() -> None:
    with pytest.raises(mc.UnknownFormatError, match=r"no writer named or with the extension 'nope' \(writers: .*bvh"
                                                     r".*extensions: .*\.glb"):
        get_registry().writer_for("x.bvh", "nope")


def test_batch_output_extension_follows_to() -> None:
    from mocapcompress.batching.plan import writer_for_batch

    assert writer_for_batch("gltf") == ("gltf", ".glb")  # a writer name: its first extension
    assert writer_for_batch("GLTF") == ("gltf", ".gltf")  # not a name: the extension itself
    assert writer_for_batch(".glb") == ("gltf", ".glb")
    assert writer_for_batch("bvh") == ("bvh", ".bvh")
    with pytest.raises(mc.UnknownFormatError, match="no writer named or with the extension 'nope'"):
        writer_for_batch("nope")


def test_convert_to_glb_by_extension(tmp_path: Path) -> None:
    pytest.importorskip("pygltflib")
    out = tmp_path / "walk.out"  # an extension no writer claims: only --to can choose
    assert main(["convert", str(ROOT / "fixtures" / "walk.bvh"), str(out), "--to", "glb"]) == 0
    assert out.read_bytes()[:4] == b"glTF"  # binary glTF, not the .gltf text form


# ----------------------------------------------------------------------------------------------
# The example plugin's reader and writer, in process


EXAMPLE = ROOT / "examples" / "mocapcompress-jsonpose"


@pytest.fixture
def jsonpose(site: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """examples/mocapcompress-jsonpose importable from its source, found through an entry point as if installed."""
    monkeypatch.syspath_prepend(str(EXAMPLE))
    info = site / "mocapcompress_jsonpose-0.1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: mocapcompress-jsonpose\nVersion: 0.1.0\n")
    (info / "entry_points.txt").write_text("[mocapcompress]\nmocapcompress-jsonpose = mocapcompress_jsonpose\n")


def test_example_round_trip_sparse_and_dense(jsonpose: None, tmp_path: Path) -> None:
    from mocapcompress.testing import make_clip

    clip = make_clip(frames=12)
    sparse = clip.keyframed([0, 5, 11])
    mc.write(tmp_path / "s.poses.json", sparse)
    back = mc.read(tmp_path / "s.poses.json")
    assert isinstance(back, mc.KeyframedClip) and back.keys.tolist() == [0, 5, 11] and back.num_frames == 12
    assert np.array_equal(back.rotations, sparse.rotations)  # full precision: exactly what was written
    assert np.array_equal(back.translations, sparse.translations)
    assert back.skeleton.names == clip.skeleton.names and np.array_equal(back.skeleton.is_end, clip.skeleton.is_end)
    assert np.array_equal(back.skeleton.offsets, clip.skeleton.offsets) and back.metadata["unit"] == 0.01

    mc.write(tmp_path / "d.poses.json", clip)  # every frame a key: read back as a dense Clip
    dense = mc.read(tmp_path / "d.poses.json")
    assert isinstance(dense, mc.Clip) and np.array_equal(dense.rotations, clip.rotations)
    # found by content too, under a name whose extension no reader claims
    (tmp_path / "renamed.txt").write_bytes((tmp_path / "d.poses.json").read_bytes())
    assert isinstance(mc.read(tmp_path / "renamed.txt"), mc.Clip)


def test_example_reports_bad_input_as_format_errors_not_as_its_own_bugs(jsonpose: None, tmp_path: Path) -> None:
    from mocapcompress.testing import make_clip

    bad = tmp_path / "bad.poses.json"
    bad.write_text('{"format": "mocapcompress-jsonpose",\n "version": 1,,}')
    with pytest.raises(mc.FormatError, match=r"bad.poses.json:2:15: not JSON"):
        mc.read(bad)
    good = tmp_path / "good.poses.json"
    mc.write(good, make_clip(frames=4).keyframed([0, 3]))
    doc = json.loads(good.read_text())
    del doc["offsets"]
    bad.write_text(json.dumps(doc))
    with pytest.raises(mc.FormatError) as info:
        mc.read(bad)
    assert str(info.value) == f"{bad}: missing field 'offsets'" and not isinstance(info.value, PluginError)
    doc = json.loads(good.read_text())
    doc["keys"][1]["rotations"][0] = [0.0, 0.0, 0.0, 2.0]
    bad.write_text(json.dumps(doc))
    with pytest.raises(mc.FormatError, match="not a unit quaternion"):
        mc.read(bad)


def test_example_refuses_cubic_keys(jsonpose: None, tmp_path: Path) -> None:
    from mocapcompress.testing import make_clip

    k = make_clip(frames=10).keyframed([0, 9])
    cubic = mc.KeyframedClip(k.skeleton, k.fps, 10, k.keys, k.rotations, k.translations, interpolation="cubic")
    with pytest.raises(mc.UnsupportedFeatureError, match="linear keys only"):
        mc.write(tmp_path / "c.poses.json", cubic)
    assert not (tmp_path / "c.poses.json").exists()
