"""The plugin host: entry-point discovery, isolation of broken plugins, clashes, blocking."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import mocapcompress as mc
from mocapcompress.host import manager as plugins
from mocapcompress.cli import main
from mocapcompress.errors import PluginError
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
    assert "mocapcompress.compression.methods.builtin" in out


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
    assert "mocapcompress.compression.methods.builtin" in rows["saliency"]


def test_plugins_lists_versions_and_hooks(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plugins"]) == 0
    rows = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()}
    for name, hooks in (("mocapcompress-bvh", "mocap_readers, mocap_writers"), ("mocapcompress-asfamc", "mocap_readers"),
                        ("mocapcompress.compression.methods.builtin", "mocap_compressors")):
        assert f"mocapcompress {mc.__version__}" in rows[name] and rows[name].rstrip().endswith(hooks), rows[name]
