"""The pictures are valid PNG/SVG files of the asked size with something drawn on them."""

from __future__ import annotations

import base64
import io
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib", reason="the 'plot' extra is part of the test environment")  # noqa: E402
import matplotlib.image as mpimg

from mocapcompress.compression.pipeline import compress
from mocapcompress.errors import MissingDependencyError, MocapError, OptionError
from mocapcompress.plot import plot_error, plot_poses, plot_saliency
from mocapcompress.plot.report import report_data, write_report
from mocapcompress.testing import make_clip

SVG_NS = "{http://www.w3.org/2000/svg}"


def assert_png(source: Path | bytes, width: int, height: int, min_ink: float = 0.02) -> np.ndarray:
    """Decode a PNG, check its pixel size, and that it is not blank (ink = pixels off the white background)."""
    data = source if isinstance(source, bytes) else source.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG signature"
    img = mpimg.imread(io.BytesIO(data), format="png")
    assert img.shape[:2] == (height, width), f"{img.shape[1]}x{img.shape[0]} px, asked {width}x{height}"
    rgb = img[..., :3]
    ink = np.any(np.abs(rgb - 1.0) > 0.1, axis=-1).mean()
    assert ink > min_ink, f"only {ink:.2%} of the pixels are drawn on"
    assert rgb.std() > 0.05
    return img


def assert_svg(path: Path, width: int, height: int, dpi: float) -> ET.Element:
    root = ET.parse(path).getroot()  # well-formed XML
    assert root.tag == f"{SVG_NS}svg"
    for attr, px in (("width", width), ("height", height)):
        m = re.fullmatch(r"([0-9.]+)pt", root.get(attr, ""))
        assert m, f"{attr}={root.get(attr)!r}"
        assert float(m.group(1)) == pytest.approx(px / dpi * 72.0)  # pixels at dpi, in points
    drawn = root.findall(f".//{SVG_NS}path") + root.findall(f".//{SVG_NS}use")
    assert len(drawn) > 50, "the SVG holds almost no drawing"
    return root


@pytest.fixture(scope="module")
def clip():
    return make_clip(frames=150, fps=60.0, seed=5)


@pytest.mark.parametrize("size", [(640, 480, 80.0), (1000, 700, 96.0), (333, 217, 72.0)])
def test_saliency_png_has_the_asked_size(tmp_path: Path, clip, size) -> None:
    w, h, dpi = size
    path, data = plot_saliency(clip, tmp_path / "s.png", "b0_j1", width=w, height=h, dpi=dpi)
    assert path == tmp_path / "s.png"
    assert_png(path, w, h)
    assert data.label.startswith("b0_j1.")


def test_saliency_svg_by_extension(tmp_path: Path, clip) -> None:
    path, _ = plot_saliency(clip, tmp_path / "s.svg", "root", "Xposition", width=900, height=500, dpi=100)
    assert_svg(path, 900, 500, 100)
    assert "Xposition (cm)" in path.read_text()  # the axis label, with its unit
    # Same command, same bytes: no date in the file.
    again, _ = plot_saliency(clip, tmp_path / "t.svg", "root", "Xposition", width=900, height=500, dpi=100)
    assert again.read_bytes() == path.read_bytes()


def test_error_and_poses_pngs(tmp_path: Path, clip) -> None:
    path, data = plot_error(clip, tmp_path / "e.png", ["saliency", "uniform"], ratio=0.1, width=800, height=400)
    assert_png(path, 800, 400)
    assert len(data.methods) == 2
    kclip, _ = compress(clip)
    path, data = plot_poses(kclip, tmp_path / "p.png", limit=4, width=700, height=300, dpi=70)
    assert_png(path, 700, 300)
    assert data.frames.size == 4


def test_poses_svg(tmp_path: Path, clip) -> None:
    kclip, _ = compress(clip, "uniform", num_keys=6)
    path, _ = plot_poses(kclip, tmp_path / "p.svg", width=600, height=400, dpi=50)
    assert_svg(path, 600, 400, 50)


def test_drawn_curves_change_the_picture(tmp_path: Path, clip) -> None:
    """A different curve gives a different picture (the plot draws the data, not a template)."""
    a, _ = plot_saliency(clip, tmp_path / "a.png", "b0_j1", "Zrotation", width=400, height=300)
    b, _ = plot_saliency(clip, tmp_path / "b.png", "b1_j2", "Xrotation", width=400, height=300)
    ia, ib = assert_png(a, 400, 300), assert_png(b, 400, 300)
    assert np.abs(ia - ib).mean() > 0.005


def test_frame_window_zooms_the_picture(tmp_path: Path, clip) -> None:
    full, _ = plot_saliency(clip, tmp_path / "full.png", "b0_j1", width=500, height=300)
    part, data = plot_saliency(clip, tmp_path / "part.png", "b0_j1", window=(20, 60), width=500, height=300)
    assert data.curve.size == clip.num_frames  # the data stays the whole clip's
    assert np.abs(assert_png(full, 500, 300) - assert_png(part, 500, 300)).mean() > 0.005
    path, _ = plot_error(clip, tmp_path / "e.png", ["uniform"], num_keys=8, window=(0, 30), width=500, height=300)
    assert_png(path, 500, 300)
    for bad in ((60, 20), (-1, 10), (0, clip.num_frames)):
        with pytest.raises(OptionError, match="frame range"):
            plot_saliency(clip, tmp_path / "bad.png", "b0_j1", window=bad)
    assert not (tmp_path / "bad.png").exists()


def test_bad_extension_and_size(tmp_path: Path, clip) -> None:
    with pytest.raises(OptionError, match="pictures are written as .png, .svg, .pdf"):
        plot_saliency(clip, tmp_path / "s.jpg", "root")
    with pytest.raises(OptionError, match="at least 100x100"):
        plot_saliency(clip, tmp_path / "s.png", "root", width=50)
    with pytest.raises(OptionError, match="dpi"):
        plot_saliency(clip, tmp_path / "s.png", "root", dpi=0)
    with pytest.raises(MocapError, match="no_such_dir"):
        plot_saliency(clip, tmp_path / "no_such_dir" / "s.png", "root")
    assert list(tmp_path.iterdir()) == []  # nothing half-written


def test_missing_matplotlib_names_the_extra(tmp_path: Path, clip, monkeypatch: pytest.MonkeyPatch) -> None:
    for name in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ImportError
    with pytest.raises(MissingDependencyError, match=r"pip install 'mocapcompress\[plot\]'") as info:
        plot_saliency(clip, tmp_path / "s.png", "root")
    assert info.value.package == "matplotlib" and info.value.extra == "plot"
    assert not (tmp_path / "s.png").exists()
    # The data needs no matplotlib.
    from mocapcompress.plot.data import saliency_data

    assert saliency_data(clip, "root").curve.size == clip.num_frames


def test_report_png(tmp_path: Path, clip) -> None:
    kclip, stats = compress(clip, ratio=0.1)
    path = write_report(tmp_path / "r.png", clip, kclip, stats, width=900, height=900, dpi=90)
    assert_png(path, 900, 900)


def test_report_data_is_the_conversions(clip) -> None:
    kclip, stats = compress(clip, "uniform", num_keys=12)
    sal, err = report_data(clip, kclip, stats)
    np.testing.assert_array_equal(sal.keys, kclip.keys)
    (m,) = err.methods
    np.testing.assert_array_equal(m.keys, kclip.keys)
    assert m.max_error.max() == pytest.approx(stats.max_error_cm)
    assert m.stats is stats


def test_report_html_embeds_both_pictures(tmp_path: Path, clip) -> None:
    kclip, stats = compress(clip, sigma=0.08)
    path = write_report(tmp_path / "r.html", clip, kclip, stats, width=640, height=400, dpi=80)
    page = path.read_text(encoding="utf-8")
    assert page.startswith("<!DOCTYPE html>")
    images = re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', page)
    assert len(images) == 2
    for b64 in images:
        assert_png(base64.b64decode(b64), 640, 400)
    assert f"{stats.num_keys} of {stats.num_frames} frames" in page
    assert "saliency" in page and "max error" in page
    # The conversion's own sigma is the one the saliency picture used.
    sal, _ = report_data(clip, kclip, stats)
    assert sal.sigma_frames == pytest.approx(0.08 * clip.fps)


def test_report_of_a_sparse_source(tmp_path: Path, clip) -> None:
    source, _ = compress(clip, "none")  # every frame a key, as a sparse file reads back
    kclip, stats = compress(clip, ratio=0.1)
    sal, err = report_data(source, kclip, stats)
    assert err.methods[0].max_error.max() == pytest.approx(stats.max_error_cm)
    assert_png(write_report(tmp_path / "r.png", source, kclip, stats, width=600, height=600), 600, 600)


def test_report_rejects_unknown_extension_without_writing(tmp_path: Path, clip) -> None:
    kclip, stats = compress(clip)
    with pytest.raises(OptionError):
        write_report(tmp_path / "r.txt", clip, kclip, stats)
    assert list(tmp_path.iterdir()) == []
