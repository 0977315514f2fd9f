"""Mutation fuzzing of every reader: a bad file gets a clip or a MocapError naming it, nothing else.

Each example takes a seed file (a fixture, or a real file from ``../shared/data``
for the ``realdata`` tests), applies one to four mutations (truncate, flip or
overwrite bytes, delete/duplicate/swap lines and tokens, swap a number for
garbage, NaN, huge or negative values, change an integer count, insert stray
text, overwrite a binary float32) and reads it with :func:`mocapcompress.read`.

The only allowed outcomes:

- a valid :class:`~mocapcompress.Clip` or :class:`~mocapcompress.KeyframedClip`
  (finite arrays, finite positive fps);
- a :class:`~mocapcompress.errors.MocapError` whose message starts with the
  path of one of the example's files, followed by a line number for line-based
  text (BVH, ASF, AMC, the BVH sidecar, .usda, the JSON of a .gltf when the
  JSON itself is broken);

and neither a hang (each read runs under a wall-clock alarm) nor a new file in
the folder. The example count per test is ``MOCAPCOMPRESS_FUZZ_EXAMPLES``
(default 250, keeping the whole suite well under a minute); see docs/hardening.md for
the long run.
"""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import signal
import struct
import tempfile
import traceback
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import mocapcompress as mc
from mocapcompress.errors import MocapError, PluginError
from mocapcompress.model import Clip, KeyframedClip

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "fixtures"
SHARED = ROOT.parent / "shared" / "data"

EXAMPLES = int(os.environ.get("MOCAPCOMPRESS_FUZZ_EXAMPLES", "250"))
#: Seconds one read may take before it counts as a hang (the seeds read in well under 1 s).
TIME_LIMIT = float(os.environ.get("MOCAPCOMPRESS_FUZZ_TIME_LIMIT", "20"))

FUZZ = settings(
    max_examples=EXAMPLES,
    deadline=None,  # the alarm below bounds each example; hypothesis' deadline would be flaky on CI
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much],
    database=None,
    # The bounded CI run replays the same examples every time; a longer run (the env var) explores anew.
    derandomize="MOCAPCOMPRESS_FUZZ_EXAMPLES" not in os.environ,
)

# ----------------------------------------------------------------------------------------------
# Seeds


@dataclass(frozen=True)
class Seed:
    """A file to mutate, the reader to use, and the untouched files it needs beside it."""

    fmt: str
    path: Path
    companions: tuple[Path, ...] = ()
    lines: bool = True  # errors must carry a line number (text formats)
    options: tuple[tuple[str, object], ...] = ()
    reads: str = ""  # name of the companion to read when the mutated file is a side file (.bin, sidecar)

    def __repr__(self) -> str:  # short names in hypothesis' falsifying-example report
        return f"Seed({self.fmt}, {self.path.name})"


def _fixture_seeds() -> dict[str, list[Seed]]:
    bvh = [Seed("bvh", FIXTURES / n) for n in ("bvh_mixed_orders.bvh", "bvh_line_endings.bvh", "bvh_one_line.bvh")]
    usd = sorted(FIXTURES.glob("usd_*.usda"))
    return {
        "bvh": bvh,
        "asf": [Seed("asf", FIXTURES / "acclaim.asf")],
        "amc": [Seed("amc", FIXTURES / "acclaim_01.amc", (FIXTURES / "acclaim.asf",))],
        "gltf": [Seed("gltf", FIXTURES / "gltf_two_joints.gltf", lines=False)],
        "usd": [Seed("usd", p) for p in usd],
    }


def _real_seeds() -> dict[str, list[Seed]]:
    """A few small real files per format (large ones would only slow each example down)."""
    b, a, g, u = SHARED / "bvh", SHARED / "asfamc", SHARED / "gltf", SHARED / "usd"
    return {
        "bvh": [Seed("bvh", b / n) for n in (
            "bvh_anim_test_simple.bvh", "pybvh_full_precision_frame_time.bvh", "tmoco_arm_frametime1.bvh",
            "ja_oneFrame.bvh", "bvhio_example.bvh", "dme_rest_1frame.bvh", "fairmotion_sinusoidal.bvh",
            "pybvh_test2_yxz_crlf.bvh")],
        "asf": [Seed("asf", a / n) for n in ("01_fairmotion_copy.asf", "02.asf", "35.asf")],
        "amc": [Seed("amc", a / "02_03.amc", (a / "02.asf",))],
        "gltf": [
            Seed("gltf", g / "RiggedSimple.glb", lines=False),
            Seed("gltf", g / "RiggedFigure.glb", lines=False),
            Seed("gltf", g / "SimpleSkin.gltf", lines=False),
            Seed("gltf", g / "RiggedSimple_gltf" / "RiggedSimple.gltf",
                 (g / "RiggedSimple_gltf" / "RiggedSimple0.bin",), lines=False),
            Seed("gltf", g / "RiggedSimple_gltf" / "RiggedSimple0.bin",
                 (g / "RiggedSimple_gltf" / "RiggedSimple.gltf",), lines=False, reads="RiggedSimple.gltf"),
        ],
        "usd": [Seed("usd", u / n) for n in (
            "openusd_usdview_arm.usda", "openusd_skelCache_populate.usda", "assimp_simple-skin-animation-test.usda",
            "openusd_bakeSkinning_lbs.usda")]
        + [Seed("usd", u / "RiggedSimple.usdz", lines=False)],
    }


# ----------------------------------------------------------------------------------------------
# Mutations: (op, a, b) triples applied deterministically, so hypothesis can shrink them.

GARBAGE = [b"nan", b"NaN", b"inf", b"-inf", b"1e308", b"-1e308", b"1e400", b"1e-320", b"0", b"-0", b"-1",
           b"-999999", b"99999999999999999999", b"9223372036854775808", b"abc", b"", b"1.2.3", b"0x10",
           b"+", b"-", b"1e", b".", b"1,5", b"\xff\xfe"]
#: Garbage for the readers hardened against hostile input (every reader, glTF included).
HOSTILE_GARBAGE = [*GARBAGE,
           # extreme floats and huge timelines (a frame count, a last time sample, a sidecar's source_frames)
           b"1e30", b"-1e30", b"1e300", b"1e12", b"1000000000000", b"999999999", b"1000000000", b"3.4e38",
           b"9" * 4400]  # an integer past Python's 4,300-digit limit
SNIPPETS = [b"{", b"}", b"[", b"]", b"\n", b"\r", b"\x00", b" ", b"\t", b"#", b"\"", b",", b":", b"(", b")",
            b"JOINT X", b"End Site", b"MOTION\n", b"Frames: 3\n", b"CHANNELS 3", b":root", b"begin", b"end",
            b"def Xform \"x\" {", b"1e308 ", b"nan "]
FLOATS = [float("nan"), float("inf"), float("-inf"), 1e30, -1e30, 0.0, -1.0, 1e-30, 3.4e38]

NUMBER = re.compile(rb"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
INTEGER = re.compile(rb"(?<![\w.+-])\d+(?![\w.])")
TOKEN = re.compile(rb"[^\s{}\[\](),:\"]+")

OPS = ("truncate", "flip", "byte", "delete_line", "duplicate_line", "swap_lines", "delete_token",
       "duplicate_token", "number", "count", "insert", "float32", "hostile_path", "deep")

#: Asset paths a mutated USD layer may name: FIFOs inside and outside the model's folder (opening
#: either would hang the read, which the alarm reports), a device, files outside, URIs.
#: run_example creates the FIFOs; "outside" is a sibling of the model's folder.
HOSTILE_ASSETS = [b"./pipe.usda", b"pipe.usda", b"../outside/pipe.usda", b"../outside/layer.usda", b"/dev/zero",
                  b"/dev/stdin", b"/proc/self/fd/0", b"/etc/passwd", b"file:///etc/hosts.usda", b"http://x.invalid/a.usda",
                  b"../../../../../../etc/shadow.usda", b"./sub/../../outside/pipe.usda", b"./self.usda", b""]
HOSTILE_ARCS = [b"subLayers = [@{}@]", b"references = @{}@</X>", b"payload = @{}@", b"prepend references = @{}@",
                b"clips = {{ dictionary d = {{ asset[] assetPaths = [@{}@] }} }}"]

#: Buffer and image URIs a mutated glTF may name (``@OUTSIDE@`` becomes the sibling folder's absolute
#: path): FIFOs inside and outside the model's folder (and a link to one), reached by plain, percent-encoded
#: and dotted paths; devices; other schemes; broken, odd and huge data URIs. run_example makes the FIFOs.
HOSTILE_URIS = ["pipe.bin", "./pipe.bin", "link.bin", "../outside/pipe.bin", "@OUTSIDE@/pipe.bin",
                "%2e%2e%2foutside%2fpipe.bin", "..%2Foutside%2Fpipe.bin", "sub/../../outside/pipe.bin",
                "sub%2F..%2F..%2Foutside%2Fpipe.bin", "/dev/zero", "/dev/stdin", "/proc/self/fd/0", "/etc/passwd",
                "file:///etc/passwd", "file:pipe.bin", "FILE://@OUTSIDE@/pipe.bin", "http://x.invalid/a.bin",
                "c:/a.bin", "//x.invalid/share/a.bin", "", ".", "..", "pipe.bin\u0000.txt", "pipe.bin?x=1",
                "data:application/octet-stream;base64,@@@@", "data:application/octet-stream;base64,AAA",
                "data:application/octet-stream;base64,QUJD=QUJD", "data:;base64,", "data:text/plain,hello",
                "data:application/octet-stream;base64," + "A" * (1 << 22), "DATA:application/gltf-buffer;base64,AAAA"]
_URI = re.compile(rb'"uri"\s*:\s*"(?:[^"\\]|\\.)*"')

# Positions favour the first few KB (the header: hierarchy, skeleton, JSON), where most structure is.
position = st.one_of(st.integers(0, 4096), st.integers(0, 2**31 - 1))
mutation = st.tuples(st.sampled_from(OPS), position, st.integers(0, 2**16))
mutations = st.lists(mutation, min_size=1, max_size=4)


def _nth(matches: list[re.Match[bytes]], i: int) -> re.Match[bytes] | None:
    return matches[i % len(matches)] if matches else None


def _splice(data: bytes, m: re.Match[bytes] | None, new: bytes) -> bytes:
    return data if m is None else data[: m.start()] + new + data[m.end():]


def _count(value: bytes, k: int) -> bytes:
    if len(value) > 4000:  # beyond int()'s digit limit (an earlier mutation's huge integer)
        return value[:-1]
    n = int(value)
    choices = [n + 1, n - 1, n + 2, max(n - 2, 0), 0, -1, n * 1000, 2**31, 2**63, 10**30]
    return str(choices[k % len(choices)]).encode()


def _float32(data: bytes, pos: int, k: int) -> bytes:
    """Overwrite an aligned float32 in the binary payload: a GLB's BIN chunk, a data URI, or raw bytes."""
    value = struct.pack("<f", FLOATS[k % len(FLOATS)])
    if data[:4] == b"glTF" and len(data) >= 20:
        (jlen,) = struct.unpack_from("<I", data, 12)
        start = 20 + jlen + 8
        if start + 4 <= len(data):
            off = start + (pos % ((len(data) - start) // 4)) * 4
            return data[:off] + value + data[off + 4:]
        return data
    uri = re.search(rb"base64,([A-Za-z0-9+/=]+)", data)
    if uri is not None:
        try:
            raw = bytearray(base64.b64decode(uri.group(1)))
        except ValueError:  # already broken by an earlier mutation
            return data
        if len(raw) >= 4:
            off = (pos % (len(raw) // 4)) * 4
            raw[off:off + 4] = value
        return data[: uri.start(1)] + base64.b64encode(bytes(raw)) + data[uri.end(1):]
    if len(data) >= 4 and b"\0" in data[:64]:  # a raw .bin buffer
        off = (pos % (len(data) // 4)) * 4
        return data[:off] + value + data[off + 4:]
    return data


#: Mutation kinds only the hostile-input readers get (see HOSTILE_GARBAGE).
HOSTILE_OPS = ("hostile_path", "deep")


def mutate(data: bytes, ops: list[tuple[str, int, int]], hostile: bool = True) -> bytes:
    """Apply ``ops`` to ``data`` in order; ``hostile=False`` leaves out the hostile-input kinds."""
    garbage = HOSTILE_GARBAGE if hostile else GARBAGE
    for op, a, b in ops:
        if op in HOSTILE_OPS and not hostile:
            continue
        n = len(data)
        if op == "truncate":
            data = data[: a % (n + 1)]
        elif op in ("flip", "byte") and n:
            i = a % n
            new = data[i] ^ (1 << (b % 8)) if op == "flip" else b % 256
            data = data[:i] + bytes([new]) + data[i + 1:]
        elif op in ("delete_line", "duplicate_line", "swap_lines"):
            lines = data.splitlines(keepends=True)
            if lines:
                i, j = a % len(lines), b % len(lines)
                if op == "delete_line":
                    del lines[i]
                elif op == "duplicate_line":
                    lines.insert(i, lines[i])
                else:
                    lines[i], lines[j] = lines[j], lines[i]
                data = b"".join(lines)
        elif op in ("delete_token", "duplicate_token"):
            m = _nth(list(TOKEN.finditer(data, 0, min(n, 1 << 20))), a)
            if m is not None:
                data = _splice(data, m, b"" if op == "delete_token" else m.group() + b" " + m.group())
        elif op == "number":
            data = _splice(data, _nth(list(NUMBER.finditer(data, 0, min(n, 1 << 20))), a), garbage[b % len(garbage)])
        elif op == "count":
            m = _nth(list(INTEGER.finditer(data, 0, min(n, 1 << 20))), a)
            data = data if m is None else _splice(data, m, _count(m.group(), b))
        elif op == "insert":
            i = a % (n + 1)
            data = data[:i] + SNIPPETS[b % len(SNIPPETS)] + data[i:]
        elif op == "float32":
            data = _float32(data, a, b)
        elif op == "hostile_path":
            data = _hostile_path(data, a, b)
        elif op == "deep":
            data = _deep(data, a, b)
    return data


def _gltf_json(data: bytes, edit: Callable[[bytes], bytes]) -> bytes:
    """``edit`` applied to a glTF's JSON: the whole .gltf, or a GLB's JSON chunk (the header's sizes redone)."""
    if data[:4] != b"glTF":
        return edit(data)
    if len(data) < 20:
        return data
    (jlen,) = struct.unpack_from("<I", data, 12)
    text, rest = edit(data[20:20 + jlen]), data[20 + jlen:]
    text += b" " * (-len(text) % 4)
    return data[:8] + struct.pack("<III", 20 + len(text) + len(rest), len(text), 0x4E4F534A) + text + rest


def _hostile_uri(data: bytes, a: int, b: int) -> bytes:
    """A hostile buffer or image URI in a glTF: an existing uri replaced, a buffer put first, or an image."""
    uri = json.dumps(HOSTILE_URIS[a % len(HOSTILE_URIS)]).encode()

    def edit(text: bytes) -> bytes:
        kind = b % 3
        if kind == 0:
            found = list(_URI.finditer(text))
            if found:
                return _splice(text, found[(b // 3) % len(found)], b'"uri":' + uri)
            kind = 1
        at = text.find(b'"buffers"')
        at = text.find(b"[", at) if at >= 0 else -1
        if kind == 1 and at >= 0:  # buffer 0 from now on: the views read from it
            return text[:at + 1] + b'{"byteLength":64,"uri":' + uri + b"}," + text[at + 1:]
        at = text.find(b"{")
        return text if at < 0 else text[:at + 1] + b'"images":[{"uri":' + uri + b"}]," + text[at + 1:]

    return _gltf_json(data, edit)


def _hostile_path(data: bytes, a: int, b: int) -> bytes:
    """A composition arc to a hostile asset (USD text layers); a hostile buffer or image URI (glTF)."""
    if data[:4] == b"glTF" or (data.lstrip()[:1] == b"{" and b'"asset"' in data):
        return _hostile_uri(data, a, b)
    arc = HOSTILE_ARCS[b % len(HOSTILE_ARCS)].replace(b"{}", b"%s") % HOSTILE_ASSETS[a % len(HOSTILE_ASSETS)]
    if not data.startswith(b"#usda"):
        return data
    head = re.search(rb"\A#usda[^\n]*\n\(\n", data)
    if b % 2 == 0 and head is not None and arc.startswith(b"subLayers"):
        return data[: head.end()] + b"    " + arc + b"\n" + data[head.end():]
    return data + b'\ndef "Hostile' + str(a % 7).encode() + b'" (\n    ' + arc + b"\n)\n{\n}\n"


def _deep(data: bytes, a: int, b: int) -> bytes:
    """Nesting far deeper than any real file: BVH joints, JSON arrays, USD prims."""
    depth = (500, 1000, 3000, 20000)[b % 4]
    i = a % (len(data) + 1)
    if data.lstrip().upper().startswith(b"HIERARCHY"):
        at = data.find(b"OFFSET", i)
        at = at if at >= 0 else data.find(b"OFFSET")
        if at < 0:
            return data
        nest = b"".join(b"JOINT d%d\n{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Yrotation Xrotation\n" % k
                        for k in range(depth))
        return data[:at] + nest + b"}\n" * depth + data[at:]
    if data.lstrip().startswith(b"{"):
        at = data.find(b"[", i)
        at = at if at >= 0 else data.find(b"[")
        return data if at < 0 else data[:at] + b"[" * depth + data[at:]
    if data.startswith(b"#usda"):
        return data + b"".join(b'def "p%d" {\n' % k for k in range(min(depth, 3000))) + b"}\n" * min(depth, 3000)
    return data


# ----------------------------------------------------------------------------------------------
# The oracle


class Hang(BaseException):  # not Exception: no reader's broad handler may swallow it
    """A read ran past TIME_LIMIT."""


@contextmanager
def _alarm(seconds: float) -> Iterator[None]:
    def on_alarm(signum: int, frame: object) -> None:
        raise Hang(f"read took more than {seconds} s")

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _check_clip(clip: object) -> None:
    assert isinstance(clip, (Clip, KeyframedClip)), f"the reader returned {type(clip).__name__}"
    assert np.isfinite(clip.fps) and clip.fps > 0, f"fps {clip.fps}"
    for name in ("rotations", "translations", "scales"):
        arr = getattr(clip, name)
        assert arr is None or np.all(np.isfinite(arr)), f"{name} holds non-finite values"
    assert np.all(np.isfinite(clip.skeleton.offsets)), "skeleton offsets hold non-finite values"
    norms = np.linalg.norm(clip.rotations, axis=-1)
    assert np.all(np.abs(norms - 1) < 1e-6), "rotations are not unit quaternions"


def run_example(seed: Seed, ops: list[tuple[str, int, int]]) -> bool:
    """Mutate ``seed``, read it, and fail unless the outcome is one of the allowed ones; True when it gave a clip."""
    with tempfile.TemporaryDirectory(prefix="mc-fuzz-") as tmp:
        folder = Path(tmp) / "model"
        folder.mkdir()
        if any(op == "hostile_path" for op, _, _ in ops) and hasattr(os, "mkfifo"):
            # Opening either FIFO blocks until the alarm: a hang is a read of a non-regular file, or
            # (the one outside) of a file outside the model's folder.
            outside = Path(tmp) / "outside"
            outside.mkdir()
            os.mkfifo(outside / "pipe.usda")
            (outside / "layer.usda").write_bytes(b"#usda 1.0\n")
            os.mkfifo(folder / "pipe.usda")
            os.mkfifo(outside / "pipe.bin")  # glTF buffers
            os.mkfifo(folder / "pipe.bin")
            (folder / "link.bin").symlink_to(outside / "pipe.bin")
        for c in seed.companions:
            shutil.copyfile(c, folder / c.name)
        target = folder / seed.path.name
        mutated = mutate(seed.path.read_bytes(), ops)
        target.write_bytes(mutated.replace(b"@OUTSIDE@", str(Path(tmp) / "outside").encode()))
        primary = folder / seed.reads if seed.reads else target
        got_clip = False
        before = sorted(os.listdir(folder))
        outside_before = sorted(os.listdir(Path(tmp)))
        try:
            with _alarm(TIME_LIMIT), warnings.catch_warnings():
                warnings.simplefilter("ignore")  # usd-core's diagnostics arrive as warnings: allowed
                clip = mc.read(primary, seed.fmt, **dict(seed.options))
        except MocapError as exc:
            _check_error(seed, folder, target, exc)
        except Hang:
            raise
        except Exception:  # anything else is a bug in a reader
            pytest.fail(f"{seed!r} {ops}: an exception escaped the reader:\n{traceback.format_exc()}")
        else:
            _check_clip(clip)
            _check_write_back(seed, clip)
            got_clip = True
        assert sorted(os.listdir(folder)) == before, "reading created or removed a file"
        assert sorted(os.listdir(Path(tmp))) == outside_before, "reading created a file outside the model's folder"
    return got_clip


#: Formats a clip that read is written to and read back from (the project's writers and readers).
WRITE_BACK = {"bvh": (".bvh",), "usd": (".bvh", ".usda"), "amc": (".bvh",), "asf": (".bvh",),
              # a clip read from glTF is written into its (mutated) source asset when it can be
              "gltf": (".glb", ".gltf", ".bvh")}


def _check_write_back(seed: Seed, clip: Clip | KeyframedClip) -> None:
    """A clip that read is written; an output a write reports must read back (or the write refuses)."""
    for ext in WRITE_BACK.get(seed.fmt, ()):
        with tempfile.TemporaryDirectory(prefix="mc-fuzz-out-") as tmp:
            out = Path(tmp) / f"back{ext}"
            try:
                with _alarm(TIME_LIMIT), warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    mc.write(out, clip)
            except PluginError:  # a MocapError too, but the host's wrapping of an exception that escaped
                pytest.fail(f"{seed!r}: an exception escaped the {ext} writer:\n{traceback.format_exc()}")
            except MocapError as exc:
                # refused before writing: allowed, in one line naming the output
                assert str(exc).startswith(f"{out}:") or seed.fmt != "gltf", f"the refusal names no output: {exc}"
                assert "\n" not in str(exc), f"a refusal of more than one line: {exc!r}"
                assert not any(Path(tmp).iterdir()), "a refused write left a file"
                continue
            try:
                with _alarm(TIME_LIMIT), warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    mc.read(out)
            except MocapError as exc:
                pytest.fail(f"{seed!r}: the {ext} output the writer reported as written does not read back: {exc}")


def _check_error(seed: Seed, folder: Path, target: Path, exc: MocapError) -> None:
    text = str(exc)
    named = [p for p in sorted(folder.iterdir()) if p.is_file() and text.startswith(f"{p}:")]
    assert named, f"the message does not start with the file's path: {text!r}"
    if not seed.lines and not (target.suffix == ".gltf" and "JSON" in text):
        return
    if named[0].suffix not in (".bvh", ".json", ".asf", ".amc", ".usda", ".gltf"):
        return
    has_line = re.match(rf"{re.escape(str(named[0]))}:\d+(:\d+)?: ", text) is not None
    if named[0].suffix == ".usda" and not has_line and "not a readable USD file" not in text:
        # A parsed stage has no line numbers (usd-core keeps none): scene errors name the prim path instead.
        assert "</" in text or "no Skeleton prim" in text, f"no line number or prim path: {text!r}"
        return
    assert has_line, f"no line number: {text!r}"


#: Where a run appends one line per fuzz test: its name, the examples run and the reads that gave a clip.
REPORT = os.environ.get("MOCAPCOMPRESS_FUZZ_REPORT", "")


def _fuzz(seeds: list[Seed]) -> Callable[..., None]:
    counts = {"examples": 0, "clips": 0}

    @FUZZ
    @given(seed=st.sampled_from(seeds), ops=mutations)
    def check(seed: Seed, ops: list[tuple[str, int, int]]) -> None:
        counts["examples"] += 1
        counts["clips"] += run_example(seed, ops)

    def run() -> None:
        check()
        # Every example ran (hypothesis stops early only when it runs out of distinct inputs).
        assert counts["examples"] >= EXAMPLES, counts
        if REPORT:
            with open(REPORT, "a", encoding="utf-8") as fh:
                fh.write(f"{os.environ.get('PYTEST_CURRENT_TEST', '?').split(' ')[0]}\t{counts['examples']} examples"
                         f"\t{counts['clips']} read to a clip (and written back)\n")

    return run


# ----------------------------------------------------------------------------------------------
# Tests


def test_mutations_are_deterministic_and_change_the_data() -> None:
    data = (FIXTURES / "bvh_mixed_orders.bvh").read_bytes()
    ops = [("number", 5, 0), ("delete_line", 3, 0)]
    assert mutate(data, ops) == mutate(data, ops) != data
    assert b"nan" in mutate(data, [("number", 0, 0)])
    assert mutate(data, [("truncate", 10, 0)]) == data[:10]
    glb = (b"glTF" + struct.pack("<II", 2, 0) + struct.pack("<I", 4) + b"JSON{}  " + struct.pack("<I", 8) + b"BIN\0"
           + bytes(8))
    assert np.isnan(struct.unpack_from("<f", mutate(glb, [("float32", 0, 0)]), 32)[0])


def test_the_oracle_rejects_an_unnamed_error(tmp_path: Path) -> None:
    seed = Seed("bvh", FIXTURES / "bvh_one_line.bvh")
    with pytest.raises(AssertionError, match="does not start with"):
        _check_error(seed, tmp_path, tmp_path / "x.bvh", MocapError("something failed"))
    (tmp_path / "x.bvh").write_text("")
    with pytest.raises(AssertionError, match="no line number"):
        _check_error(seed, tmp_path, tmp_path / "x.bvh", MocapError(f"{tmp_path / 'x.bvh'}: broken"))


@pytest.mark.parametrize("fmt", ["bvh", "asf", "amc", "gltf", "usd"])
def test_fuzz_fixtures(fmt: str) -> None:
    if fmt in ("gltf",):
        pytest.importorskip("pygltflib")
    if fmt == "usd":
        pytest.importorskip("pxr")
    _fuzz(_fixture_seeds()[fmt])()


def test_fuzz_sparse_bvh_and_sidecar(tmp_path_factory: pytest.TempPathFactory) -> None:
    """A sparse BVH written by the project, with its sidecar; either file is mutated."""
    src = tmp_path_factory.mktemp("sparse")
    clip = mc.read(FIXTURES / "walk.bvh")
    assert isinstance(clip, Clip)
    bvh, keys = mc.write(src / "sparse.bvh", clip.keyframed(np.r_[0:clip.num_frames - 1:15, clip.num_frames - 1]))
    seeds = [Seed("bvh", bvh, (keys,)), Seed("bvh", keys, (bvh,), reads=bvh.name)]
    _fuzz(seeds)()


def test_fuzz_gltf_pair_written_by_the_project(tmp_path_factory: pytest.TempPathFactory) -> None:
    """A .gltf and .bin the project wrote (the .gltf records the .bin's SHA-256); either file is mutated."""
    pytest.importorskip("pygltflib")
    src = tmp_path_factory.mktemp("pair")
    clip = mc.read(FIXTURES / "gltf_two_joints.gltf", fps=8)
    bin_, gltf = mc.write(src / "pair.gltf", clip)
    seeds = [Seed("gltf", gltf, (bin_,), lines=False), Seed("gltf", bin_, (gltf,), lines=False, reads=gltf.name)]
    _fuzz(seeds)()


@pytest.mark.realdata
@pytest.mark.parametrize("fmt", ["bvh", "asf", "amc", "gltf", "usd"])
def test_fuzz_real_files(fmt: str) -> None:
    if fmt == "gltf":
        pytest.importorskip("pygltflib")
    if fmt == "usd":
        pytest.importorskip("pxr")
    seeds = [s for s in _real_seeds()[fmt] if s.path.is_file()]
    assert seeds, f"no real {fmt} seed files under {SHARED}"
    _fuzz(seeds)()


def test_hostile_uris_reach_gltf_buffers_and_images() -> None:
    """The glTF hostile-URI mutation replaces a uri, puts a buffer first or adds an image; a GLB stays a GLB."""
    gltf = (FIXTURES / "gltf_two_joints.gltf").read_bytes()
    for b, where in ((0, "buffers"), (1, "buffers"), (2, "images")):
        doc = json.loads(mutate(gltf, [("hostile_path", 0, b)]))
        assert doc[where][0]["uri"] == "pipe.bin"
    assert len(json.loads(mutate(gltf, [("hostile_path", 1, 1)]))["buffers"]) == 2
    assert "/dev/zero" in mutate(gltf, [("hostile_path", HOSTILE_URIS.index("/dev/zero"), 0)]).decode()
    head = b'{"asset":{"version":"2.0"},"buffers":[{"byteLength":8}]}'
    head += b" " * (-len(head) % 4)
    glb = (b"glTF" + struct.pack("<III", 2, 28 + len(head) + 8, len(head)) + b"JSON" + head
           + struct.pack("<I", 8) + b"BIN\0" + bytes(8))
    out = mutate(glb, [("hostile_path", 3, 0)])  # no uri to replace: a buffer goes first
    (total, jlen) = struct.unpack_from("<I", out, 8)[0], struct.unpack_from("<I", out, 12)[0]
    assert total == len(out) and jlen % 4 == 0
    doc = json.loads(out[20:20 + jlen])
    assert doc["buffers"][0]["uri"] == "../outside/pipe.bin" and out.endswith(b"BIN\0" + bytes(8))
