"""Hostile .gltf input: buffer URIs that point outside the model's folder or at non-regular files,
data URIs that disagree with byteLength, JSON nested too deep, integers past int()'s digit limit.

Every case is a one-line FormatError naming the file; nothing blocks (a FIFO) or reads without
bound (/dev/zero). See docs/hardening.md ("glTF buffer URIs").
"""

from __future__ import annotations

import base64
import json
import os
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import pytest

from mocapcompress import conversion
from mocapcompress.cli import main
from mocapcompress.errors import FormatError, MocapError
from mocapcompress.model import KeyframedClip

pytest.importorskip("pygltflib")

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "gltf_two_joints.gltf"


def _doc() -> tuple[dict[str, Any], bytes]:
    doc = json.loads(FIXTURE.read_text())
    blob = base64.b64decode(doc["buffers"][0]["uri"].partition(",")[2])
    return doc, blob


def _model(folder: Path, uri: str | None = "model.bin", name: str = "model.gltf") -> Path:
    """``folder/name`` with its buffer at ``uri`` (``model.bin`` is written beside it)."""
    folder.mkdir(parents=True, exist_ok=True)
    doc, blob = _doc()
    (folder / "model.bin").write_bytes(blob)
    if uri is not None:
        doc["buffers"][0]["uri"] = uri
    path = folder / name
    path.write_text(json.dumps(doc, indent=1))
    return path


def _refused(path: Path, pattern: str, **options: Any) -> str:
    with pytest.raises(FormatError) as info:
        conversion.read(path, **options)
    text = str(info.value)
    assert "\n" not in text
    assert text.startswith(f"{path}: buffers[0]"), text
    assert pattern in text, text
    return text


def test_the_model_with_its_bin_reads(tmp_path: Path) -> None:
    clip = conversion.read(_model(tmp_path / "m"))
    assert clip.skeleton.names == ("hip", "knee")


@pytest.mark.parametrize("uri", ["../secret.bin", "%2e%2e%2fsecret.bin", "..%2Fsecret.bin", "sub/../../secret.bin"])
def test_a_relative_path_out_of_the_folder_is_refused(tmp_path: Path, uri: str) -> None:
    _, blob = _doc()
    (tmp_path / "secret.bin").write_bytes(blob)  # a valid buffer: only the rule refuses it
    (tmp_path / "m" / "sub").mkdir(parents=True)
    path = _model(tmp_path / "m", uri)
    text = _refused(path, "is outside the model's folder")
    assert f"refusing the uri {uri!r}: {tmp_path / 'secret.bin'}" in text
    assert "allow_external=true" in text


def test_an_absolute_path_is_refused(tmp_path: Path) -> None:
    _, blob = _doc()
    (tmp_path / "secret.bin").write_bytes(blob)
    _refused(_model(tmp_path / "m", str(tmp_path / "secret.bin")), "is outside the model's folder")
    _refused(_model(tmp_path / "m", "/etc/passwd"), "is outside the model's folder")


def test_a_symlink_out_of_the_folder_is_refused(tmp_path: Path) -> None:
    _, blob = _doc()
    (tmp_path / "secret.bin").write_bytes(blob)
    path = _model(tmp_path / "m", "link.bin")
    (tmp_path / "m" / "link.bin").symlink_to(tmp_path / "secret.bin")
    _refused(path, f"{tmp_path / 'secret.bin'} is outside the model's folder")
    # A link inside the folder to a file inside it is fine: real paths are compared.
    (tmp_path / "m" / "inner.bin").symlink_to(tmp_path / "m" / "model.bin")
    assert conversion.read(_model(tmp_path / "m", "inner.bin")).num_frames > 0


@pytest.mark.parametrize("uri", ["file:///etc/passwd", "FILE:model.bin", "http://x.invalid/a.bin", "c:/a.bin"])
def test_urls_are_refused(tmp_path: Path, uri: str) -> None:
    text = _refused(_model(tmp_path / "m", uri), "only a relative path to a file in the model's folder or a data: URI")
    assert repr(uri) in text
    _refused(_model(tmp_path / "m", uri), "only a relative path", allow_external=True)


@pytest.mark.parametrize("uri", ["/dev/zero", "/dev/null", "/dev/stdin", "/proc/self/fd/0"])
def test_devices_are_refused_even_with_allow_external(tmp_path: Path, uri: str) -> None:
    if not os.path.exists(uri):
        pytest.skip(f"{uri} does not exist here")
    path = _model(tmp_path / "m", uri)
    for allow in (False, True):
        with pytest.raises(FormatError, match=r"buffers\[0\]: refusing the uri .*not a regular file") as info:
            conversion.read(path, allow_external=allow)
        assert str(info.value).startswith(f"{path}: ")


def test_a_folder_and_an_empty_uri_are_refused(tmp_path: Path) -> None:
    (tmp_path / "m" / "dir.bin").mkdir(parents=True)
    _refused(_model(tmp_path / "m", "dir.bin"), "is a folder, not a regular file")
    _refused(_model(tmp_path / "m", ""), "is a folder, not a regular file")


def test_a_nul_byte_is_refused(tmp_path: Path) -> None:
    _refused(_model(tmp_path / "m", "model.bin\u0000x"), "not a file name")


def _within(seconds: float, action: Any, what: str, fifos: Path) -> Any:
    """``action()`` in a thread: its result, or the exception it raised; the test fails if it has not
    finished in ``seconds`` (a blocked open or read of a FIFO under ``fifos``, unblocked before failing)."""
    outcome: list[Any] = []

    def run() -> None:
        try:
            outcome.append(action())
        except BaseException as exc:  # noqa: BLE001 - handed to the test
            outcome.append(exc)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    thread.join(seconds)
    if thread.is_alive():
        # Unblock the thread (open a writer on every FIFO) so the test process can exit.
        for fifo in fifos.rglob("*"):
            if fifo.is_fifo():
                os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
        pytest.fail(f"{what} blocked for more than {seconds} s")
    return outcome[0]


def _read_with_timeout(path: Path, seconds: float = 10.0, **options: Any) -> BaseException | None:
    """Read ``path`` in a thread; fail if it has not finished in ``seconds``. The exception, or None."""
    result = _within(seconds, lambda: conversion.read(path, **options), f"reading {path}", path.parent.parent)
    return result if isinstance(result, BaseException) else None


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="os.mkfifo is not available on this platform")
@pytest.mark.parametrize("where", ["inside", "outside"])
@pytest.mark.parametrize("allow", [False, True])
def test_a_fifo_never_blocks(tmp_path: Path, where: str, allow: bool) -> None:
    folder = tmp_path / "m"
    folder.mkdir()
    fifo = folder / "pipe.bin" if where == "inside" else tmp_path / "pipe.bin"
    os.mkfifo(fifo)
    path = _model(folder, "pipe.bin" if where == "inside" else "../pipe.bin")
    exc = _read_with_timeout(path, allow_external=allow)
    assert isinstance(exc, FormatError), exc
    assert str(exc) == (f"{path}: buffers[0]: refusing the uri {fifo.name if where == 'inside' else '../pipe.bin'!r}: "
                        f"{folder / ('pipe.bin' if where == 'inside' else '../pipe.bin')} is a FIFO, "
                        "not a regular file")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="os.mkfifo is not available on this platform")
def test_a_fifo_never_blocks_the_cli(tmp_path: Path) -> None:
    """The whole command in a subprocess: a hang would be the subprocess timing out."""
    os.mkfifo(tmp_path / "pipe.bin")
    path = _model(tmp_path / "m", "../pipe.bin")
    proc = subprocess.run([sys.executable, "-m", "mocapcompress", "convert", str(path), str(tmp_path / "out.bvh"),
                           "-o", "allow_external=true"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1
    assert proc.stderr.strip().endswith("is a FIFO, not a regular file"), proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out.bvh").exists()


def test_allow_external_reads_an_outside_regular_file(tmp_path: Path) -> None:
    _, blob = _doc()
    (tmp_path / "shared").mkdir()
    (tmp_path / "shared" / "buffer.bin").write_bytes(blob)
    path = _model(tmp_path / "m", "../shared/buffer.bin")
    _refused(path, "is outside the model's folder")
    inside = conversion.read(_model(tmp_path / "ref", "model.bin"))
    outside = conversion.read(path, allow_external=True)
    assert (outside.rotations == inside.rotations).all()


def test_allow_external_from_the_cli(tmp_path: Path) -> None:
    _, blob = _doc()
    (tmp_path / "buffer.bin").write_bytes(blob)
    path = _model(tmp_path / "m", "../buffer.bin")
    assert main(["-q", "convert", str(path), str(tmp_path / "out.bvh")]) == 1
    assert not (tmp_path / "out.bvh").exists()
    assert main(["-q", "convert", str(path), str(tmp_path / "out.bvh"), "-o", "allow_external=true"]) == 0
    assert (tmp_path / "out.bvh").is_file()


def test_never_more_than_byte_length_is_read(tmp_path: Path) -> None:
    """A buffer file longer than byteLength is read up to byteLength (a huge file costs nothing extra)."""
    _, blob = _doc()
    path = _model(tmp_path / "m")
    with open(tmp_path / "m" / "model.bin", "ab") as f:
        f.truncate(len(blob) + (1 << 34))  # a sparse 16 GiB tail
    from mocapcompress_gltf._container import load

    asset = load(path)
    assert len(asset.buffers[0]) == len(blob)


def test_a_missing_and_a_short_file_keep_their_messages(tmp_path: Path) -> None:
    _refused(_model(tmp_path / "m", "nope.bin"), "cannot read 'nope.bin' (No such file or directory)")
    path = _model(tmp_path / "m")
    (tmp_path / "m" / "model.bin").write_bytes(b"\0" * 8)
    _refused(path, "is truncated: byteLength")


def _data_model(folder: Path, payload_change: Any = None, byte_length: int | None = None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    doc, blob = _doc()
    data = payload_change(blob) if payload_change else blob
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(data).decode()
    if byte_length is not None:
        doc["buffers"][0]["byteLength"] = byte_length
    path = folder / "embedded.gltf"
    path.write_text(json.dumps(doc))
    return path


def test_a_data_uri_must_match_byte_length(tmp_path: Path) -> None:
    _, blob = _doc()
    assert conversion.read(_data_model(tmp_path)).num_frames > 0
    assert conversion.read(_data_model(tmp_path, lambda b: b + b"\0\0")).num_frames > 0  # padding: allowed
    text = _refused(_data_model(tmp_path, lambda b: b + bytes(1 << 20)), "the data URI holds")
    assert text.endswith(f"the data URI holds {len(blob) + (1 << 20)} bytes, but byteLength is {len(blob)}")
    _refused(_data_model(tmp_path, byte_length=1), "the data URI holds")
    _refused(_data_model(tmp_path, byte_length=2**63), f"is truncated: byteLength {2**63}, but {len(blob)} bytes")


def test_a_data_uri_size_is_refused_before_decoding(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import base64 as b64

    def no_decode(*args: Any, **kwargs: Any) -> bytes:
        raise AssertionError("decoded")

    path = _data_model(tmp_path, lambda b: b * 1000)
    monkeypatch.setattr(b64, "b64decode", no_decode)
    _refused(path, "the data URI holds")


def _deep_doc(depth: int) -> str:
    """The fixture with ``depth`` nested arrays in asset.extras, on line 3."""
    doc, _ = _doc()
    nest = "[" * depth + "]" * depth
    return json.dumps(doc, indent=1).replace('"asset": {', '"asset": {\n "extras": {"deep": ' + nest + '},', 1)


@pytest.mark.parametrize("depth", [150, 900, 5000, 100_000])
def test_deep_nesting_is_a_format_error_at_its_line(tmp_path: Path, depth: int) -> None:
    path = tmp_path / "deep.gltf"
    path.write_text(_deep_doc(depth))
    with pytest.raises(FormatError) as info:
        conversion.read(path)
    exc = info.value
    assert exc.message == "glTF JSON: arrays and objects nested more than 100 deep"
    assert exc.line == 3 and exc.column is not None
    assert str(exc).startswith(f"{path}:3:")


def test_modest_nesting_reads(tmp_path: Path) -> None:
    path = tmp_path / "ok.gltf"
    path.write_text(_deep_doc(50))
    assert conversion.read(path).num_frames > 0


def test_a_huge_integer_is_a_format_error_at_its_line(tmp_path: Path) -> None:
    doc, _ = _doc()
    text = json.dumps(doc, indent=1).replace('"scene": 0', '"scene": ' + "9" * 4400, 1)
    path = tmp_path / "huge.gltf"
    path.write_text(text)
    line = text[: text.index("9" * 4400)].count("\n") + 1
    with pytest.raises(FormatError) as info:
        conversion.read(path)
    exc = info.value
    assert "\n" not in str(exc)
    assert exc.line == line and exc.message.startswith("glTF JSON: an integer of more than ")
    # A long digit run inside a string is no integer: the read goes on (and the real one is found).
    text2 = text.replace('"generator": "', '"generator": "' + "1" * 5000, 1)
    path.write_text(text2)
    with pytest.raises(FormatError) as info:
        conversion.read(path)
    assert info.value.line == line


def test_deep_and_huge_in_a_glb(tmp_path: Path) -> None:
    import struct

    for body in (_deep_doc(5000), json.dumps(_doc()[0]).replace('"scene": 0', '"scene": ' + "9" * 4400)):
        chunk = body.encode() + b" " * (-len(body) % 4)
        glb = b"glTF" + struct.pack("<II", 2, 20 + len(chunk)) + struct.pack("<I", len(chunk)) + b"JSON" + chunk
        path = tmp_path / "x.glb"
        path.write_bytes(glb)
        with pytest.raises(FormatError, match=r"GLB JSON chunk: (arrays and objects nested|an integer of more)"):
            conversion.read(path)


def test_the_bin_is_a_side_file(tmp_path: Path) -> None:
    from mocapcompress.host.registry import get_registry

    path = _model(tmp_path / "m", "model%20data.bin")
    (tmp_path / "m" / "model.bin").rename(tmp_path / "m" / "model data.bin")
    reader = get_registry().reader_for(path).item
    assert reader.name == "gltf" and reader.side_files is not None
    assert list(reader.side_files(path)) == [tmp_path / "m" / "model data.bin"]
    assert list(reader.side_files(_data_model(tmp_path / "e"))) == []
    assert list(reader.side_files(tmp_path / "nope.gltf")) == []  # never raises
    (tmp_path / "junk.gltf").write_bytes(b"\xff{[")
    assert list(reader.side_files(tmp_path / "junk.gltf")) == []


def test_a_conversion_never_overwrites_the_bin(tmp_path: Path) -> None:
    path = _model(tmp_path / "m")
    bin_file = tmp_path / "m" / "model.bin"
    before = bin_file.read_bytes()
    with pytest.raises(MocapError, match="refusing to write the output onto the input file"):
        conversion.convert(path, bin_file, to_format="gltf")
    assert bin_file.read_bytes() == before
    # An output whose own .bin would be the input's buffer.
    other = _model(tmp_path / "n", "out.bin")
    (tmp_path / "n" / "out.bin").write_bytes(before)
    with pytest.raises(MocapError, match="refusing to write the output onto the input file"):
        conversion.convert(other, tmp_path / "n" / "out.gltf")
    assert (tmp_path / "n" / "out.bin").read_bytes() == before
    assert not (tmp_path / "n" / "out.gltf").exists()
    assert main(["-q", "convert", str(path), str(bin_file), "--to", "gltf"]) == 1
    assert bin_file.read_bytes() == before


# ----------------------------------------------------------------------------------------------
# A .gltf and its .bin under kill -9 (issue 17, item 4): the .gltf records its .bin's SHA-256.


def _walk() -> Any:
    import mocapcompress as mc

    return mc.read(Path(__file__).resolve().parents[1] / "fixtures" / "walk.bvh")


def test_a_torn_pair_is_refused_naming_both_files(tmp_path: Path) -> None:
    """Pair A, then pair B over it; A's .bin beside B's .gltf (and B's .bin beside A's .gltf) is refused."""
    import mocapcompress as mc

    clip = _walk()
    out = tmp_path / "x.gltf"
    mc.write(out, clip)
    a_gltf, a_bin = out.read_bytes(), out.with_suffix(".bin").read_bytes()
    mc.write(out, clip.keyframed(list(range(0, clip.num_frames - 1, 9)) + [clip.num_frames - 1]))
    b_gltf, b_bin = out.read_bytes(), out.with_suffix(".bin").read_bytes()
    assert a_bin != b_bin
    assert mc.read(out).num_frames == clip.num_frames  # the pair as written reads
    for main_bytes, bin_bytes in ((b_gltf, a_bin), (a_gltf, b_bin)):
        out.write_bytes(main_bytes)
        out.with_suffix(".bin").write_bytes(bin_bytes)
        with pytest.raises(FormatError) as info:
            mc.read(out)
        text = str(info.value)
        assert "\n" not in text
        # A .bin shorter than the .gltf's byteLength is also said to be truncated.
        assert text.startswith(f"{out}: buffers[0]"), text
        assert f"{out.with_suffix('.bin')} is not the buffer file written with this .gltf" in text, text
        assert "interrupted write" in text
    out.write_bytes(b_gltf)
    out.with_suffix(".bin").write_bytes(b_bin)
    back = mc.read(out)
    assert isinstance(back, KeyframedClip) and back.num_keys == len(range(0, clip.num_frames - 1, 9)) + 1


def test_only_the_side_buffer_carries_a_digest(tmp_path: Path) -> None:
    """.glb and embedded .gltf hold their buffer; a .glb written from a tool-written .gltf drops its record."""
    import mocapcompress as mc
    from mocapcompress_gltf._container import BIN_DIGEST
    from mocapcompress_gltf._write import summary  # noqa: F401 - the module loads

    clip = _walk()
    mc.write(tmp_path / "p.gltf", clip)
    doc = json.loads((tmp_path / "p.gltf").read_text())
    assert len(doc["buffers"][0]["extras"][BIN_DIGEST]) == 64
    mc.write(tmp_path / "e.gltf", clip, embed=True)
    assert "extras" not in json.loads((tmp_path / "e.gltf").read_text())["buffers"][0]
    # Rewriting the tool-written .gltf as its source asset: as .glb and embedded, no stale record.
    again = mc.read(tmp_path / "p.gltf")
    for name, embed in (("r.glb", False), ("r2.gltf", True)):
        mc.write(tmp_path / name, again, embed=embed)
        text = (tmp_path / name).read_bytes()
        assert BIN_DIGEST.encode() not in text
        assert mc.read(tmp_path / name).num_frames == clip.num_frames
    mc.write(tmp_path / "r3.gltf", again)
    rec = json.loads((tmp_path / "r3.gltf").read_text())["buffers"][0]["extras"][BIN_DIGEST]
    import hashlib

    assert rec == hashlib.sha256((tmp_path / "r3.bin").read_bytes()).hexdigest()


def test_other_producers_pairs_and_a_bad_record(tmp_path: Path) -> None:
    path = _model(tmp_path / "m")  # no record: read as it is
    assert conversion.read(path).num_frames > 0
    doc = json.loads(path.read_text())
    doc["buffers"][0]["extras"] = {"mocapcompress:sha256": 12}
    path.write_text(json.dumps(doc))
    with pytest.raises(FormatError, match=r"buffers\[0\]\.extras\['mocapcompress:sha256'\] must be a hex string"):
        conversion.read(path)


# ----------------------------------------------------------------------------------------------
# Timelines the conversion cannot hold (issue 17, item 6)


def _last_key_at(tmp_path: Path, seconds: float) -> Path:
    import struct

    doc, blob = _doc()
    data = bytearray(blob)
    data[4:8] = struct.pack("<f", seconds)  # the second (last) key time
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(bytes(data)).decode()
    doc["accessors"][0]["max"] = [seconds]
    path = tmp_path / "long.gltf"
    path.write_text(json.dumps(doc))
    return path


def test_a_huge_timeline_is_refused_before_allocating(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import tracemalloc

    path = _last_key_at(tmp_path, 1e6)  # 1e6 s at 120 fps: 1.2e8 frames, under the 10^9-frame format limit
    monkeypatch.setenv("MOCAPCOMPRESS_MEMORY_LIMIT", str(8 << 30))
    tracemalloc.start()
    try:
        with pytest.raises(FormatError) as info:
            conversion.read(path, fps=120)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    text = str(info.value)
    assert text.startswith(f"{path}: animations[0] lasts 1e+06 s at 120 fps: a timeline of 120000001 frames x 2 "
                           "joints would need about 123 GB to convert, more than the 8.59 GB available"), text
    assert "\n" not in text
    assert peak < 64 << 20, peak  # refused before any array of the timeline's size
    monkeypatch.setenv("MOCAPCOMPRESS_MEMORY_LIMIT", str(1 << 40))
    assert conversion.read(path, fps=120).num_frames == 120_000_001  # sparse: the keys alone fit


def test_absurd_key_times_are_refused(tmp_path: Path) -> None:
    path = _last_key_at(tmp_path, 1e9)
    with pytest.raises(FormatError, match=r"animations\[0\] lasts 1e\+09 s: at 120 fps that is more than "
                                          r"1000000000 frames"):
        conversion.read(path, fps=120)


# ----------------------------------------------------------------------------------------------
# The writer re-reads a clip's source asset (gltf:source): the reader's rules, no internal errors.


def _rewrite(clip: Any, out: Path, seconds: float = 20.0) -> list[str]:
    """Write ``clip`` to ``out`` in a thread (a blocked open fails the test); the warnings' texts."""
    import warnings

    import mocapcompress as mc

    def write() -> list[str]:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            mc.write(out, clip)
        return [str(w.message) for w in caught]

    result = _within(seconds, write, f"writing {out}", out.parent.parent)
    if isinstance(result, BaseException):
        raise result
    return list(result)


def _fell_back(out: Path, warned: list[str], reason: str) -> None:
    import mocapcompress as mc
    from mocapcompress_gltf import asset_extras

    assert any(reason in w and "writing a new skinned figure" in w for w in warned), warned
    assert all("\n" not in w for w in warned)
    assert "mocapcompress:rewritten_by" not in asset_extras(out)  # a new figure, not the source asset
    assert mc.read(out).skeleton.names == ("hip", "knee")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="os.mkfifo is not available on this platform")
def test_a_source_swapped_for_a_fifo_never_blocks_the_writer(tmp_path: Path) -> None:
    from mocapcompress_gltf._container import read_regular

    src = _model(tmp_path / "m")
    clip = conversion.read(src)
    src.unlink()
    os.mkfifo(src)
    out = tmp_path / "o" / "out.glb"
    out.parent.mkdir()
    _fell_back(out, _rewrite(clip, out), "is no longer there")
    # The race the is_file() check leaves: the open itself refuses a FIFO without blocking on it.
    with pytest.raises(FormatError, match=r"refusing to read a FIFO: only regular files are read"):
        read_regular(src)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="os.mkfifo is not available on this platform")
def test_a_source_edited_to_name_an_outside_buffer_is_not_followed(tmp_path: Path) -> None:
    """Between read and write the source's buffer uri is pointed at a FIFO outside: refused, never opened."""
    src = _model(tmp_path / "m")
    clip = conversion.read(src)
    os.mkfifo(tmp_path / "pipe.bin")
    (tmp_path / "secret.bin").write_bytes(_doc()[1])
    for uri in ("../pipe.bin", "../secret.bin", str(tmp_path / "secret.bin")):
        doc = json.loads(src.read_text())
        doc["buffers"][0]["uri"] = uri
        src.write_text(json.dumps(doc))
        out = tmp_path / "o" / "out.gltf"
        out.parent.mkdir(exist_ok=True)
        _fell_back(out, _rewrite(clip, out), "cannot be read again")


def test_allow_external_carries_to_the_rewrite(tmp_path: Path) -> None:
    """A clip read with allow_external=true is rewritten into its source, whose buffer is outside its folder."""
    from mocapcompress_gltf import asset_extras

    (tmp_path / "shared").mkdir()
    (tmp_path / "shared" / "buffer.bin").write_bytes(_doc()[1])
    src = _model(tmp_path / "m", "../shared/buffer.bin")
    out = tmp_path / "o" / "out.glb"
    out.parent.mkdir()
    assert _rewrite(conversion.read(src, allow_external=True), out) == []
    assert asset_extras(out)["mocapcompress:rewritten_by"]
    assert conversion.read(out).skeleton.names == ("hip", "knee")


@pytest.mark.parametrize(("edit", "reason"), [
    (lambda d: d.update(meshes=[{"primitives": [{"attributes": {"POSITION": 99}}]}]), "an accessor index 99 is out"),
    (lambda d: d.update(meshes=[{"primitives": [{"attributes": {"POSITION": -1}}]}]), "an accessor index -1 is out"),
    (lambda d: d["skins"][0].update(inverseBindMatrices=77), "an accessor index 77 is out of range"),
    (lambda d: d.update(images=[{"bufferView": 9}]), "a bufferView index 9 is out of range"),
    (lambda d: d["nodes"][0].update(extensions={"EXT_mesh_gpu_instancing": {"attributes": {"T": 99}}}),
     "an accessor index 99"),
    (lambda d: d["bufferViews"].append({"buffer": 7, "byteLength": 4}), "bufferViews[1] refers to buffer 7"),
    (lambda d: d["bufferViews"].append({"buffer": 0, "byteLength": 4000}), "bufferViews[1] ends at byte 4000"),
    (lambda d: (d["animations"][0]["samplers"].append({"input": 90, "output": 91}),
                d["animations"][0]["channels"].append({"sampler": 1, "target": {"path": "weights", "node": 0}})),
     "animations[0].samplers[1] refers to an accessor out of range"),
    (lambda d: d["animations"][0]["channels"].append({"sampler": 5, "target": {"path": "weights", "node": 0}}),
     "animations[0].channels[1] refers to sampler 5"),
])
def test_a_hostile_source_falls_back_to_a_new_figure(tmp_path: Path, edit: Any, reason: str) -> None:
    """What the reader does not check (it reads one skin and animation) but the rewrite follows."""
    doc, _ = _doc()
    edit(doc)
    src = tmp_path / "m" / "src.gltf"
    src.parent.mkdir()
    src.write_text(json.dumps(doc))
    clip = conversion.read(src)
    for name in ("out.glb", "out.gltf"):
        out = tmp_path / "o" / name
        out.parent.mkdir(exist_ok=True)
        _fell_back(out, _rewrite(clip, out), reason)


@pytest.mark.parametrize("edit", [
    lambda d: d.update(images=[{"uri": "a\u0000b.png"}]),
    lambda d: d.update(images=[{"uri": "x" * 5000 + ".png"}]),
    lambda d: d.update(meshes=[{"primitives": [{"attributes": {}, "targets": [3]}]}]),
    lambda d: d.update(meshes=[{"primitives": [{"attributes": {"POSITION": "x"}}]}]),
])
def test_odd_but_harmless_source_parts_are_kept(tmp_path: Path, edit: Any) -> None:
    from mocapcompress_gltf import asset_extras

    doc, _ = _doc()
    edit(doc)
    src = tmp_path / "m" / "src.gltf"
    src.parent.mkdir()
    src.write_text(json.dumps(doc))
    out = tmp_path / "o" / "out.glb"
    out.parent.mkdir()
    assert _rewrite(conversion.read(src), out) == []
    assert asset_extras(out)["mocapcompress:rewritten_by"]
    assert conversion.read(out).skeleton.names == ("hip", "knee")


# ----------------------------------------------------------------------------------------------
# Found by the long fuzz runs (each: the reproducer, then the fix's rule)


@pytest.mark.parametrize("rotation", [[1e308, 0, 0, 1], [0, 1e308, 1e308, 0], [1e-320, 0, 0, 0]])
def test_a_node_rotation_of_extreme_components_is_a_unit_rest_rotation(tmp_path: Path, rotation: list[float]) -> None:
    """SimpleSkin.gltf with a node rotation of 1e308: its norm overflowed, the rest rotation became NaN
    (the Skeleton does not check it) and the glTF writer failed with an internal error on write-back."""
    import warnings

    import numpy as np

    import mocapcompress as mc

    doc, _ = _doc()
    doc["nodes"][1]["rotation"] = rotation
    path = tmp_path / "m.gltf"
    path.write_text(json.dumps(doc))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow warning either
        clip = conversion.read(path)
    big = np.asarray(rotation) / np.max(np.abs(rotation))
    assert np.allclose(np.abs(clip.skeleton.rest_rotations[1]), np.abs(big / np.linalg.norm(big)))
    for name in ("back.glb", "back.gltf"):
        mc.write(tmp_path / name, clip)
        assert np.all(np.isfinite(mc.read(tmp_path / name).skeleton.rest_rotations))


def test_animated_rotations_of_extreme_components_read_as_their_direction(tmp_path: Path) -> None:
    import struct

    doc, blob = _doc()
    data = bytearray(blob)
    data[8:24] = struct.pack("<4f", 3e38, 0, 0, 3e38)  # first key's output: a 90-degree turn about x, huge
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(bytes(data)).decode()
    path = tmp_path / "m.gltf"
    path.write_text(json.dumps(doc))
    clip = conversion.read(path, sparse=False, fps=4)
    import numpy as np

    assert np.allclose(np.abs(clip.rotations[0, 1]), [2**-0.5, 0, 0, 2**-0.5])


@pytest.mark.parametrize("extras", [{}, {"tool": "x"}])
def test_a_source_buffers_own_extras_are_kept(tmp_path: Path, extras: Any) -> None:
    """The digest goes into buffer 0's extras beside what the source had there (an empty object stays one)."""
    import mocapcompress as mc
    from mocapcompress_gltf._container import BIN_DIGEST

    doc, _ = _doc()
    doc["buffers"][0]["extras"] = extras
    src = tmp_path / "m" / "src.gltf"
    src.parent.mkdir()
    src.write_text(json.dumps(doc))
    clip = conversion.read(src)
    for name in ("out.glb", "out.gltf"):
        mc.write(tmp_path / name, clip)
        raw = (tmp_path / name).read_bytes()
        out = json.loads(raw[20:20 + int.from_bytes(raw[12:16], "little")] if name.endswith(".glb") else raw)
        got = out["buffers"][0].get("extras")
        if name.endswith(".glb"):
            assert got == extras
        else:
            assert {k: v for k, v in got.items() if k != BIN_DIGEST} == extras and len(got[BIN_DIGEST]) == 64
        assert mc.read(tmp_path / name).skeleton.names == ("hip", "knee")


KILL_BETWEEN_RENAMES = """
import os, sys
from mocapcompress import atomic
import mocapcompress as mc

real, calls = os.replace, []
def replace_then_die(src, dst):
    real(src, dst)
    calls.append(dst)
    if len(calls) == 1:
        os._exit(9)  # like kill -9 right after the first rename: no cleanup, no rollback
atomic.os.replace = replace_then_die
mc.write(sys.argv[1], mc.read(sys.argv[2]))
"""


def test_a_kill_between_the_renames_leaves_a_pair_the_reader_refuses(tmp_path: Path) -> None:
    """Over another program's pair (no digest record), the new .gltf lands first: the torn state is detected."""
    import mocapcompress as mc

    out = tmp_path / "x.gltf"
    clip = _walk()
    mc.write(out, clip.keyframed(list(range(0, clip.num_frames - 1, 9)) + [clip.num_frames - 1]))
    doc = json.loads(out.read_text())
    del doc["buffers"][0]["extras"]  # as another producer writes it: nothing to check a .bin against
    out.write_text(json.dumps(doc))
    old_bin = out.with_suffix(".bin").read_bytes()
    walk = Path(__file__).resolve().parents[1] / "fixtures" / "walk.bvh"
    done = subprocess.run([sys.executable, "-c", KILL_BETWEEN_RENAMES, str(out), str(walk)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 9, done.stderr
    assert out.with_suffix(".bin").read_bytes() == old_bin  # the kill came before the .bin's rename
    assert "extras" in json.loads(out.read_text())["buffers"][0]  # the new .gltf, with its record
    with pytest.raises(FormatError, match="is not the buffer file written with this .gltf"):
        mc.read(out)
