"""``mocapcompress plot saliency | error | poses`` on BVH files, synthetic and bundled."""

from __future__ import annotations

import io
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib", reason="the 'plot' extra is part of the test environment")

from test_plot_images import assert_png, assert_svg

from mocapcompress import conversion
from mocapcompress.cli import main
from mocapcompress.compression.methods.saliency import saliency_analysis
from mocapcompress.compression.pipeline import compress
from mocapcompress.plot.data import saliency_data
from mocapcompress.testing import make_clip


def main_plot(argv, out=None, err=None) -> int:
    """``mocapcompress plot ARGV...`` through the real CLI entry point."""
    return main(["plot", *argv], out, err)

ROOT = Path(__file__).resolve().parents[1]
WALK = ROOT / "fixtures" / "walk.bvh"


def run(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    code = main_plot(list(argv), out, err)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture
def bvh(tmp_path: Path) -> Path:
    path = tmp_path / "synthetic.bvh"
    conversion.write(path, make_clip(frames=160, fps=40.0, seed=11))
    return path


def test_saliency_command(tmp_path: Path, bvh: Path) -> None:
    out_png = tmp_path / "s.png"
    code, out, err = run("saliency", str(bvh), "--joint", "b0_j1", "--channel", "Xrotation", "-O", str(out_png),
                         "--width", "700", "--height", "450", "--dpi", "90")
    assert code == 0, err
    assert_png(out_png, 700, 450)
    clip = conversion.read(bvh)
    d = saliency_data(clip, "b0_j1", "Xrotation")
    assert f"wrote {out_png}: b0_j1.Xrot, {len(d.runs)} candidate clusters" in out
    assert f"of {saliency_analysis(clip).keys.size} keys" in out


def test_saliency_options_and_ratio(tmp_path: Path, bvh: Path) -> None:
    clip = conversion.read(bvh)
    code, out, err = run("saliency", str(bvh), "--joint", "root", "--sigma", "0.1", "--ratio", "0.2",
                         "--compress-option", "smooth_extrema=false", "-O", str(tmp_path / "s.svg"))
    assert code == 0, err
    assert_svg(tmp_path / "s.svg", 1200, 700, 100)
    keys = compress(clip, "saliency", ratio=0.2, sigma=0.1, smooth_extrema=False)[0].keys
    assert f"of {keys.size} keys" in out


def test_saliency_default_output_and_joint(tmp_path: Path, bvh: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    code, out, err = run("saliency", str(bvh))
    assert code == 0, err
    assert_png(tmp_path / "synthetic_saliency.png", 1200, 700)


def test_frames_window(tmp_path: Path, bvh: Path) -> None:
    for kind in ("saliency", "error"):
        target = tmp_path / f"{kind}.png"
        code, out, err = run(kind, str(bvh), "--frames", "20:80", "-O", str(target),
                             "--width", "500", "--height", "300")
        assert code == 0, err
        assert_png(target, 500, 300)


def test_error_command(tmp_path: Path, bvh: Path) -> None:
    code, out, err = run("error", str(bvh), "--methods", "saliency,uniform", "--ratio", "0.1",
                         "-O", str(tmp_path / "e.png"), "--width", "640", "--height", "360")
    assert code == 0, err
    assert_png(tmp_path / "e.png", 640, 360)
    clip = conversion.read(bvh)
    stats = [compress(clip, m, ratio=0.1)[1] for m in ("saliency", "uniform")]
    assert f"{stats[0].num_keys} keys each" in out
    # The file stores no unit, so it is a guess: errors are in % of body height, as the stats give them.
    assert f"saliency max {stats[0].max_error_pct:.3g}%" in out
    assert f"uniform max {stats[1].max_error_pct:.3g}%" in out
    # Declared, the unit is drawn in: cm.
    code, out, err = run("error", str(bvh), "--methods", "saliency", "--ratio", "0.1", "-o", "unit=cm",
                         "-O", str(tmp_path / "c.png"))
    declared = compress(conversion.read(bvh, unit="cm"), "saliency", ratio=0.1)[1]
    assert code == 0 and f"saliency max {declared.max_error_cm:.3g} cm" in out, out + err


def test_poses_command_dense_and_sparse(tmp_path: Path, bvh: Path) -> None:
    code, out, err = run("poses", str(bvh), "--max-poses", "5", "-O", str(tmp_path / "p.png"))
    assert code == 0, err
    assert_png(tmp_path / "p.png", 1200, 800, min_ink=0.005)  # thin stick figures: little ink
    keys = compress(conversion.read(bvh))[0].num_keys
    assert f"5 of {keys} key poses" in out
    # A sparse file (BVH + sidecar) shows its own keys.
    sparse = tmp_path / "sparse.bvh"
    kclip, _ = compress(conversion.read(bvh), "uniform", num_keys=7)
    conversion.write(sparse, kclip)
    code, out, err = run("poses", str(sparse), "-O", str(tmp_path / "q.png"))
    assert code == 0, err
    assert "7 of 7 key poses" in out
    code, out, err = run("poses", str(sparse), "--sigma", "0.1", "-O", str(tmp_path / "r.png"))
    assert code == 1 and "already sparse" in err


@pytest.mark.parametrize("argv, message", [
    (["saliency", "{bvh}", "--joint", "nope"], "no joint 'nope'"),
    (["saliency", "{bvh}", "--joint", "b0_j0", "--channel", "Xposition"], "no moving 'Xposition' curve"),
    (["saliency", "{bvh}", "--compress-option", "bogus=1"], "unknown saliency option(s) bogus"),
    (["saliency", "{bvh}", "-O", "{tmp}/s.gif"], "pictures are written as .png, .svg, .pdf"),
    (["error", "{bvh}", "--methods", "saliency,nope"], "nope"),
    (["error", "{bvh}", "-o", "unit=furlong"], "option unit='furlong' must be cm, mm, m, inch"),
    (["poses", "{tmp}/missing.bvh"], "no such file"),
    (["error", "{bvh}", "--frames", "50:10"], "frame range 50:10"),
])
def test_errors_are_one_line_and_exit_1(tmp_path: Path, bvh: Path, argv: list[str], message: str) -> None:
    code, out, err = run(*[a.format(bvh=bvh, tmp=tmp_path) for a in argv])
    assert code == 1
    assert err.startswith("mocapcompress: error: ") and message in err and err.count("\n") == 1
    assert not list(tmp_path.glob("*.png")) and not list(tmp_path.glob("*.gif"))


def test_usage_errors_exit_2(bvh: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert run("sideways", str(bvh))[0] == 2
    assert run("poses", str(bvh), "--max-poses", "0")[0] == 2
    assert run("error", str(bvh), "--ratio", "0.1", "--num-keys", "5")[0] == 2
    assert run("saliency", str(bvh), "--frames", "10-20")[0] == 2


def test_missing_matplotlib_exit_1(tmp_path: Path, bvh: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    for name in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    code, out, err = run("error", str(bvh), "-O", str(tmp_path / "e.png"))
    assert code == 1
    assert "Plotting needs the 'matplotlib' package: pip install 'mocapcompress[plot]'" in err


def _documented_commands() -> list[list[str]]:
    """The ``mocapcompress plot`` commands docs/plots.md gives for the README pictures."""
    import shlex

    text = (ROOT / "docs" / "plots.md").read_text(encoding="utf-8")
    return [shlex.split(line)[2:] for line in text.splitlines()
            if line.startswith("mocapcompress plot ") and "docs/images/" in line]


def _picture_flag(argv: list[str]) -> int:
    """Where the picture path's flag is in ``argv`` (-O or --output; -o is a reader option)."""
    return next(i for i, a in enumerate(argv) if a in ("-O", "--output"))


def test_readme_pictures_come_from_the_documented_commands(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Each documented command runs and redraws the committed picture (else: regenerate them)."""
    import matplotlib.image as mpimg

    commands = _documented_commands()
    assert {c[0] for c in commands} == {"saliency", "error", "poses"}
    monkeypatch.chdir(ROOT)  # the commands use paths relative to the repository root
    for argv in commands:
        committed = ROOT / argv[_picture_flag(argv) + 1]
        argv[_picture_flag(argv) + 1] = str(tmp_path / committed.name)
        code, out, err = run(*argv)
        assert code == 0, err
        fresh = assert_png(tmp_path / committed.name, *mpimg.imread(committed).shape[1::-1], min_ink=0.005)
        diff = np.abs(fresh - mpimg.imread(committed)).mean()
        assert diff < 0.01, f"{committed} is stale (mean pixel difference {diff:.3f}): rerun docs/plots.md's commands"
    # The wave (frames ~100-150) is where the right arm's saliency clusters are.
    d = saliency_data(conversion.read(WALK), "RightArm", "Zrotation")
    assert d.runs.size and np.any((d.picks > 100) & (d.picks < 150))


@pytest.mark.parametrize("name", ["bvh_line_endings.bvh", "bvh_mixed_orders.bvh", "bvh_one_line.bvh"])
def test_tiny_bvh_fixtures(tmp_path: Path, fixtures_dir: Path, name: str) -> None:
    """Two- and three-frame files still make valid pictures (no clusters, first and last keys)."""
    path = fixtures_dir / name
    clip = conversion.read(path)
    for kind in ("saliency", "error", "poses"):
        target = tmp_path / f"{kind}.png"
        code, out, err = run(kind, str(path), "-O", str(target), "--width", "400", "--height", "300")
        assert code == 0, f"{kind}: {err}"
        assert_png(target, 400, 300, min_ink=0.005)
    np.testing.assert_array_equal(compress(clip, error_cap="off")[0].keys, [0, clip.num_frames - 1])


@pytest.mark.realdata
def test_real_cmu_walk(tmp_path: Path, shared_data: Path) -> None:
    path = sorted((shared_data / "bvh").rglob("*.bvh"))[0]
    clip = conversion.read(path)
    for kind in ("saliency", "error", "poses"):
        target = tmp_path / f"{kind}.png"
        code, out, err = run(kind, str(path), "-O", str(target))
        assert code == 0, f"{kind}: {err}"
        size = {"saliency": (1200, 700), "error": (1200, 600), "poses": (1200, 800)}[kind]
        assert_png(target, *size, min_ink=0.005 if kind == "poses" else 0.02)
    joint = next(n for n, e in zip(clip.skeleton.names, clip.skeleton.is_end, strict=True) if not e)
    d = saliency_data(clip, joint)
    assert np.isin(d.picks, saliency_analysis(clip).candidates).all()
