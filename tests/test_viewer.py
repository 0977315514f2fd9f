"""The viewer page (``mocapcompress view``): built in Python, checked in headless Chromium.

The browser tests (marked ``browser``) run Debian's ``chromium`` with no
network (a host-resolver rule maps every name to nothing, and the page's own
Content-Security-Policy refuses every fetch) and read the page's self-check
from the dumped DOM: three.js's pose (GLTFLoader + AnimationMixer) against
``KeyframedClip.sample()`` at every key. They skip where chromium is absent;
``MOCAPCOMPRESS_REQUIRE_BROWSER=1`` (CI) turns that skip into a failure.
"""

from __future__ import annotations

import hashlib
import html
import io
import json
import re
import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from realdata import SHARED, cmu_clips  # tests/realdata.py

import mocapcompress as mc
from mocapcompress.cli import main
from mocapcompress.testing import make_clip
from mocapcompress.viewer import build_page, prepare, prepare_clip, three_version, write_page
from mocapcompress.viewer.page import ViewerClip

ASSETS = Path(mc.__file__).parent / "viewer" / "assets"
FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
#: The self-check's bound: three.js pose vs sample(), as a fraction of body height.
TOLERANCE = 1e-4


def chromium() -> str:
    path = shutil.which("chromium") or ("/usr/bin/chromium" if Path("/usr/bin/chromium").is_file() else None)
    if path is None:
        pytest.skip("chromium is not installed (apt-get install chromium)")
    return path


def _chromium_args(tmp: Path, budget_ms: int) -> list[str]:
    return [
        chromium(), "--headless", "--no-sandbox", "--disable-gpu",
        # WebGL on the CPU: Chromium no longer falls back to SwiftShader without being told to.
        "--enable-unsafe-swiftshader",
        "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run",
        "--host-resolver-rules=MAP * ~NOTFOUND",  # no network, whatever the page might try
        f"--user-data-dir={tmp / 'chromium-profile'}", f"--virtual-time-budget={budget_ms}",
    ]


def selftest(page: Path, tmp: Path, budget_ms: int = 8000) -> dict[str, Any]:
    """The page's ``<pre id="selftest">`` JSON after loading it from file:// in headless Chromium."""
    run = subprocess.run([*_chromium_args(tmp, budget_ms), "--dump-dom", page.absolute().as_uri()],
                         capture_output=True, text=True, timeout=180)
    m = re.search(r'<pre id="selftest">(.*?)</pre>', run.stdout, re.S)
    assert m and m.group(1).strip(), f"no self-check in the page (chromium said: {run.stderr[-2000:]})"
    result: dict[str, Any] = json.loads(html.unescape(m.group(1)))
    result["_dom"] = run.stdout
    return result


def screenshot(page: Path, tmp: Path, fragment: str = "", size: tuple[int, int] = (1280, 800)) -> Path:
    out = tmp / "shot.png"
    subprocess.run([*_chromium_args(tmp, 5000), f"--window-size={size[0]},{size[1]}", f"--screenshot={out}",
                    page.absolute().as_uri() + fragment], capture_output=True, timeout=180, check=True)
    return out


def assert_passes(result: dict[str, Any], clips: list[ViewerClip]) -> None:
    assert result["console_errors"] == []
    assert len(result["clips"]) == len(clips)
    for got, clip in zip(result["clips"], clips, strict=True):
        assert got["frames"] == clip.error.shape[0]
        assert got["joints"] == len(clip.names)
        assert got["keys"] == len(clip.keys)
        assert got["max_difference"] <= TOLERANCE * clip.body_height, got
        assert got["ok"]
    assert result["ok"]


@pytest.fixture(scope="module")
def two_clips() -> list[ViewerClip]:
    """Two animations in one page: a BVH walk and a synthetic clip with cubic keys."""
    walk = mc.read(FIXTURES / "walk.bvh")
    k1, _ = mc.compress(walk, ratio=0.1)
    synth = make_clip(frames=90, seed=3)
    k2, _ = mc.compress(synth, ratio=0.15, interpolation="cubic")
    return [prepare_clip(walk, k1, "walk"), prepare_clip(synth, k2, "synthetic (cubic)")]


# --- the page, without a browser ------------------------------------------------------------


def test_vendored_three_is_the_pinned_copy():
    manifest = json.loads((ASSETS / "three" / "MANIFEST.json").read_text())
    assert manifest["version"] == three_version() == "0.187.0"
    pinned = json.loads((Path(__file__).parent / "js" / "package.json").read_text())
    assert pinned["dependencies"]["three"] == manifest["version"]
    for name, entry in manifest["files"].items():
        assert hashlib.sha256((ASSETS / "three" / name).read_bytes()).hexdigest() == entry["sha256"], name
    assert "MIT License" in (ASSETS / "three" / "LICENSE").read_text()


def test_page_is_one_file_that_fetches_nothing(two_clips):
    text = build_page(two_clips)
    assert "Content-Security-Policy" in text and "default-src 'none'" in text
    assert not re.search(r"<(script|link|img)\b[^>]*\b(src|href)=", text)
    data = json.loads(re.search(r'<script type="application/json" id="mc-data">(.*?)</script>', text, re.S)[1])
    assert [c["name"] for c in data["clips"]] == ["walk", "synthetic (cubic)"]
    # The embedded glb is the writer's output, byte for byte.
    import base64

    assert base64.b64decode(data["clips"][0]["glb"]) == two_clips[0].glb


def test_prepare_compresses_with_the_given_flags(tmp_path):
    clips = prepare(FIXTURES / "walk.bvh", ratio=0.05)
    assert len(clips[0].keys) == max(2, round(0.05 * 180))
    assert clips[0].original.shape == (180, len(clips[0].names), 3)
    # metres: the walk is a human figure, whatever the file's unit
    assert 1.0 < clips[0].body_height < 2.5
    assert clips[0].error.shape == (180, len(clips[0].names))


def test_view_cli_writes_the_page(tmp_path):
    out, err = io.StringIO(), io.StringIO()
    page = tmp_path / "walk.html"
    code = main(["view", str(FIXTURES / "walk.bvh"), "-O", str(page), "--ratio", "0.1"], out, err)
    assert code == 0, err.getvalue()
    assert out.getvalue().strip() == str(page)
    data = json.loads(re.search(r'id="mc-data">(.*?)</script>', page.read_text(), re.S)[1])
    assert len(data["clips"][0]["keys"]) == 18


def test_view_cli_takes_a_compressed_file(tmp_path):
    compressed = tmp_path / "walk_keys.glb"
    assert main(["convert", str(FIXTURES / "walk.bvh"), str(compressed), "--ratio", "0.2"]) == 0
    page = tmp_path / "both.html"
    err = io.StringIO()
    assert main(["view", str(FIXTURES / "walk.bvh"), str(compressed), "-O", str(page)], io.StringIO(), err) == 0, \
        err.getvalue()
    data = json.loads(re.search(r'id="mc-data">(.*?)</script>', page.read_text(), re.S)[1])
    assert data["clips"][0]["frames"] == 180


def test_view_cli_errors_are_one_line(tmp_path):
    err = io.StringIO()
    assert main(["view", str(FIXTURES / "walk.bvh"), "-o", "page.html"], io.StringIO(), err) == 2
    assert "use --output/-O for the page" in err.getvalue()
    err = io.StringIO()
    assert main(["view", str(FIXTURES / "walk.bvh"), "-O", str(tmp_path / "x.png")], io.StringIO(), err) == 1
    assert "give -O a .html name" in err.getvalue()
    err = io.StringIO()
    other = tmp_path / "other.bvh"
    mc.write(other, make_clip(frames=20))
    assert main(["view", str(FIXTURES / "walk.bvh"), str(other), "-O", str(tmp_path / "p.html")],
                io.StringIO(), err) == 1
    assert err.getvalue().count("\n") == 1 and "joints are not the original's" in err.getvalue()


def test_error_is_distance_to_the_reconstruction():
    clip = make_clip(frames=40)
    kclip, _ = mc.compress(clip, ratio=0.2, fit=False)  # original poses at the keys: zero error there
    vc = prepare_clip(clip, kclip, "x")
    a = mc.kinematics.world_positions(clip)
    b = mc.kinematics.world_positions(kclip.sample())
    np.testing.assert_allclose(vc.error, np.linalg.norm(a - b, axis=-1) * vc.metres_per_unit, atol=1e-12)
    np.testing.assert_allclose(vc.error[kclip.keys], 0, atol=1e-9)


def test_a_z_up_clip_is_shown_standing_like_its_glb():
    from mocapcompress.orientation import reorient

    upright = make_clip(frames=40).with_metadata(unit=0.01)
    lying = reorient(upright, "Z")  # the same motion in a Z-up world
    kclip, _ = mc.compress(lying, ratio=0.2, fit=False)
    shown = prepare_clip(lying, kclip, "z")
    expected = prepare_clip(upright, reorient(kclip, "Y"), "y")
    np.testing.assert_allclose(shown.original, expected.original, atol=1e-5)
    np.testing.assert_allclose(shown.key_positions, expected.key_positions, atol=1e-5)
    assert shown.glb == expected.glb


# --- in the browser -------------------------------------------------------------------------


@pytest.mark.browser
def test_selfcheck_passes_in_chromium_for_every_animation(two_clips, tmp_path):
    page = write_page(tmp_path / "two.html", two_clips)
    result = selftest(page, tmp_path)
    assert_passes(result, two_clips)
    # the animation selector offers both
    assert result["_dom"].count("<option value=\"0\"") == 1 and "synthetic (cubic) (90 frames)" in result["_dom"]


@pytest.mark.browser
def test_screenshot_is_not_blank(two_clips, tmp_path):
    pytest.importorskip("matplotlib")
    import matplotlib.image

    page = write_page(tmp_path / "one.html", two_clips[:1])
    pixels = matplotlib.image.imread(screenshot(page, tmp_path, "#frame=worst"))
    view = pixels[: int(pixels.shape[0] * 0.7), :, :3]  # the 3-D view, above the controls
    assert view.std() > 0.02, "the 3-D view is one flat colour: WebGL drew nothing"
    # Something besides the background and grey grid: the error colours of the skeleton.
    colourful = np.abs(view[..., 0] - view[..., 1]) + np.abs(view[..., 1] - view[..., 2]) > 0.2
    assert colourful.sum() > 50


@pytest.mark.browser
@pytest.mark.realdata
@pytest.mark.parametrize("name", ["bvh/05_06.bvh", "bvh/02_01_daz.bvh", "bvh/01_03.bvh"])
def test_real_clip_page_is_small_and_passes(name, tmp_path):
    if SHARED.joinpath(name).as_posix() not in {SHARED.joinpath(p).as_posix() for p in cmu_clips()}:
        pytest.skip(f"{name} is not among the shared CMU clips")
    clips = prepare(SHARED / name)
    page = write_page(tmp_path / "page.html", clips)
    frames = clips[0].error.shape[0]
    # Under 5 MB for 3,000 frames: the fixed part (three.js, about 0.6 MB) plus a per-frame cost.
    assert page.stat().st_size < 5e6 * max(1.0, frames / 3000)
    assert_passes(selftest(page, tmp_path, budget_ms=15000), clips)


def test_every_animation_of_a_gltf_gets_a_clip(tmp_path):
    doc = json.loads((FIXTURES / "gltf_two_joints.gltf").read_text())
    second = json.loads(json.dumps(doc["animations"][0]))
    second["name"] = "bend again"
    doc["animations"].append(second)
    path = tmp_path / "two_animations.gltf"
    path.write_text(json.dumps(doc))
    clips = prepare(path, ratio=0.2)
    assert [c.name for c in clips] == ["bend", "bend again"]
    # one chosen with -o animation=...: only that one
    assert [c.name for c in prepare(path, read_options={"animation": "1"}, ratio=0.2)] == ["bend again"]


@pytest.mark.browser
def test_a_network_access_fails_the_selfcheck(tmp_path):
    """The guard is real: a page that tries the network gets a blocked fetch in its self-check."""
    clip = make_clip(frames=20)
    kclip, _ = mc.compress(clip, ratio=0.2)
    text = build_page([prepare_clip(clip, kclip, "x")])
    page = tmp_path / "leaky.html"
    leak = '<script>fetch("https://example.com/x.js").catch(() => {});</script>'
    page.write_text(text.replace("</body>", leak + "</body>"))
    result = selftest(page, tmp_path)
    assert not result["ok"]
    assert any("blocked https://example.com/x.js" in e for e in result["console_errors"]), result["console_errors"]
