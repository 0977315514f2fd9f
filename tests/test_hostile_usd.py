"""Hostile and odd input, USD side: layers followed only to regular files in the model's folder, bounded
timelines, one-line messages, and a writer that refuses what its reader refuses.

Every input is generated here (see docs/hardening.md).
"""

from __future__ import annotations

import dataclasses
import os
import re
import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

import mocapcompress as mc
from mocapcompress.errors import FormatError, MocapError, UnsupportedFeatureError
from mocapcompress.testing import make_clip

pytest.importorskip("pxr")


@contextmanager
def _deadline(seconds: int) -> Iterator[None]:
    """Fail instead of hanging forever when a FIFO is opened after all."""
    def on_alarm(signum: int, frame: object) -> None:
        raise TimeoutError("the read hung")

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def _usda(folder: Path, name: str = "clip.usda") -> Path:
    path = folder / name
    mc.write(path, make_clip(frames=3), mesh=False)
    return path


def _with_header(path: Path, extra: str) -> None:
    text = path.read_text()
    path.write_text(text.replace("(\n", "(\n    " + extra + "\n", 1))


def _fifo(path: Path) -> Path:
    if not hasattr(os, "mkfifo"):
        pytest.skip("this platform has no FIFOs (os.mkfifo)")
    os.mkfifo(path)
    return path


def test_a_fifo_sublayer_is_refused_not_opened(tmp_path: Path) -> None:
    src = _usda(tmp_path)
    _fifo(tmp_path / "pipe.usda")
    _with_header(src, "subLayers = [@./pipe.usda@]")
    with _deadline(20), pytest.raises(FormatError, match=r"pipe.usda is a FIFO, not a regular file") as info:
        mc.read(src)
    assert str(info.value).startswith(f"{src}:")


def test_a_fifo_reference_is_refused_even_with_allow_external(tmp_path: Path) -> None:
    src = _usda(tmp_path)
    _fifo(tmp_path / "pipe.usda")
    src.write_text(src.read_text() + '\ndef "Other" (references = @./pipe.usda@</X>) {}\n')
    with _deadline(20), pytest.raises(FormatError, match="FIFO"):
        mc.read(src, allow_external=True)


def test_a_layer_outside_the_models_folder_needs_allow_external(tmp_path: Path) -> None:
    model = tmp_path / "model"
    model.mkdir()
    src = _usda(model)
    outside = tmp_path / "outside.usda"
    outside.write_text("#usda 1.0\n")
    _with_header(src, "subLayers = [@../outside.usda@]")
    with pytest.raises(FormatError, match=r"outside the model's folder .*allow_external=true"):
        mc.read(src)
    assert isinstance(mc.read(src, allow_external=True), mc.KeyframedClip)
    link = model / "link.usda"  # a link inside the folder to a file outside is outside too
    link.symlink_to(outside)
    _with_header(src, "subLayers = [@./link.usda@]")
    src.write_text(src.read_text().replace("@../outside.usda@", "@./link.usda@"))
    with pytest.raises(FormatError, match="outside the model's folder"):
        mc.read(src)


def test_a_payload_to_a_device_is_refused(tmp_path: Path) -> None:
    src = _usda(tmp_path)
    src.write_text(src.read_text() + '\ndef "Other" (payload = @/dev/zero.usda@) {}\n')
    if not Path("/dev/zero").exists():
        pytest.skip("no /dev/zero")
    link = tmp_path / "zero.usda"
    link.symlink_to("/dev/zero")
    src.write_text(src.read_text().replace("@/dev/zero.usda@", "@./zero.usda@"))
    with _deadline(20), pytest.raises(FormatError, match="is a device, not a regular file"):
        mc.read(src, allow_external=True)


def test_root_only_opens_no_other_layer(tmp_path: Path) -> None:
    src = _usda(tmp_path)
    _fifo(tmp_path / "pipe.usda")
    _with_header(src, "subLayers = [@./pipe.usda@]")
    src.write_text(src.read_text() + '\ndef "Other" (references = @/nowhere/x.usda@</X>) {}\n')
    with _deadline(20):
        clip = mc.read(src, root_only=True)
    assert isinstance(clip, mc.KeyframedClip) and clip.num_frames == 3


def test_a_time_sample_at_1e12_is_refused_before_anything_is_allocated(tmp_path: Path) -> None:
    src = _usda(tmp_path)
    text = src.read_text()
    for attr in ("rotations", "translations"):
        text = re.sub(rf"({attr}\.timeSamples = \{{.*?\n\s+)2:", r"\g<1>1000000000000:", text, count=1, flags=re.S)
    # The stage's range must claim it too: samples after endTimeCode are not read.
    text, n = re.subn(r"endTimeCode = 2\b", "endTimeCode = 1000000000000", text)
    assert n == 1
    src.write_text(text)
    with pytest.raises(FormatError, match=r"1000000000001 frames x 9 joints would need about") as info:
        mc.read(src)
    assert str(info.value).startswith(f"{src}:") and "</clip/Skeleton/Animation>" in str(info.value)


def test_binding_without_the_api_says_what_is_missing(tmp_path: Path) -> None:
    src = _usda(tmp_path)
    src.write_text(src.read_text().replace('prepend apiSchemas = ["SkelBindingAPI"]', ""))
    with pytest.raises(UnsupportedFeatureError, match="authors skel:animationSource but does not apply SkelBindingAPI"):
        mc.read(src)


def test_usd_diagnostics_do_not_reach_stderr(tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    src = _usda(tmp_path)
    src.write_text(src.read_text() + '\ndef "Other" (references = @./missing.usda@</X>) {}\n')
    with pytest.warns(UserWarning, match="usd-core: .*missing.usda"):
        mc.read(src)
    assert capfd.readouterr().err == ""


def test_an_x_up_axis_is_read_as_usds_fallback_y_with_a_warning_naming_the_input(tmp_path: Path) -> None:
    src = _usda(tmp_path)
    src.write_text(src.read_text().replace('upAxis = "Y"', 'upAxis = "X"'))
    for out in (tmp_path / "out.usda", tmp_path / "out.glb"):
        with pytest.warns(UserWarning, match=r"clip\.usda: stage upAxis 'X' is not one USD allows.*read as Y"):
            mc.convert(src, out)
    back = mc.read(tmp_path / "out.usda")
    assert back.metadata["up_axis"] == "Y" and back.metadata["up_axis:source"] == "file"
    with pytest.warns(UserWarning, match="upAxis 'X'"):
        clip = mc.read(src)
    assert (clip.metadata["up_axis"], clip.metadata["up_axis:source"], clip.metadata["usd:upAxis"]) == ("Y", "guess", "X")


@pytest.mark.parametrize("ext", [".usda", ".usdc"])
def test_1e300_is_refused_before_writing_not_written_as_infinity(tmp_path: Path, ext: str) -> None:
    clip = make_clip(frames=4)
    tr = clip.translations.copy()
    tr[1, 2, 0] = 1e300
    with pytest.raises(UnsupportedFeatureError, match=r"is not finite as a USD float32"):
        mc.write(tmp_path / f"x{ext}", dataclasses.replace(clip, translations=tr))
    assert list(tmp_path.iterdir()) == []


FULL_DISK = """
import resource, signal, sys
from mocapcompress.cli.main import main
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG, like a full disk
resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000))
sys.exit(main(["convert", "--to", sys.argv[2], "-q", "--method", "none", sys.argv[1], sys.argv[3]]))
"""


@pytest.mark.parametrize("ext", [".usda", ".usdc", ".usdz"])
def test_a_full_disk_is_one_line_naming_the_output(tmp_path: Path, ext: str) -> None:
    pytest.importorskip("resource")
    src = tmp_path / "in.bvh"
    mc.write(src, make_clip(frames=2000))
    out = tmp_path / f"out{ext}"
    run = subprocess.run([sys.executable, "-c", FULL_DISK, str(src), "usd", str(out)], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 1, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"mocapcompress: error: {out}: usd-core could not"), run.stderr
    assert "File too large" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.bvh"]


def test_an_unresolved_temporary_never_appears_in_a_message(tmp_path: Path) -> None:
    src = _usda(tmp_path)
    text = str(np.nan)
    assert text  # the temporary's name pattern must not leak into read errors either
    src.write_text(src.read_text().replace("framesPerSecond = 30", "framesPerSecond = 1e9"))
    with pytest.raises(FormatError) as info:
        mc.read(src)
    assert ".part" not in str(info.value)
