"""Item 9 of "Hostile and odd input": every output a write reports as written reads back.

Generated clips with extreme values (1e30 translations, 1e300, tiny and huge scales, long chains):
a writer either refuses the clip with a MocapError before writing, or the project's own reader
reads what it wrote. glTF is written as .glb and as .gltf with its .bin.
"""

from __future__ import annotations

import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import mocapcompress as mc
from mocapcompress import rotations as rot
from mocapcompress.errors import MocapError, PluginError
from mocapcompress.model import KeyframedClip, Skeleton

EXTREME = [0.0, 1.0, -1.0, 1e-30, 1e6, 1e11, 1e12, 1.0000001e12, 1e13, 1e30, -1e30, 1e300, 3.4e38, 3.5e38, 65504.0,
           70000.0, 5e-324]
value = st.one_of(st.floats(-100, 100), st.sampled_from(EXTREME))


@st.composite
def clips(draw: st.DrawFn) -> KeyframedClip:
    J = draw(st.integers(1, 5))
    F = draw(st.integers(1, 6))
    parents = np.array([-1] + [draw(st.integers(0, j - 1)) for j in range(1, J)], np.int64)
    offsets = np.array([[draw(value) for _ in range(3)] for _ in range(J)])
    is_end = np.array([draw(st.booleans()) for _ in range(J)])
    names = tuple(f"j{j}" for j in range(J))
    sk = Skeleton(names, parents, offsets, is_end=is_end)
    q = np.array(draw(st.lists(st.floats(-1, 1), min_size=F * J * 4, max_size=F * J * 4))).reshape(F, J, 4)
    q[np.linalg.norm(q, axis=-1) < 1e-3] = rot.IDENTITY
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    t = np.broadcast_to(offsets, (F, J, 3)).copy()
    if draw(st.booleans()):
        t[draw(st.integers(0, F - 1)), draw(st.integers(0, J - 1)), draw(st.integers(0, 2))] = draw(value)
    scales = None
    if draw(st.booleans()):
        scales = np.ones((F, J, 3))
        scales[draw(st.integers(0, F - 1)), draw(st.integers(0, J - 1))] = draw(st.sampled_from(
            [1.00002, 0.5, 2.0, 1e-30, 1e5, 70000.0]))
    keys = np.arange(F)
    if F > 2 and draw(st.booleans()):
        keys = np.array([0, F - 1])
        q, t = q[keys], t[keys]
        scales = None if scales is None else scales[keys]
    fps = draw(st.sampled_from([30.0, 120.0, 1e-3, 1e5, 24.0]))
    return KeyframedClip(sk, fps, F, keys, q, t, scales)


@pytest.mark.parametrize("ext", [".bvh", ".usda", ".usdc", ".glb", ".gltf"])
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True,
          database=None)
@given(kclip=clips())
def test_every_written_output_reads_back(ext: str, kclip: KeyframedClip) -> None:
    if ext in (".usda", ".usdc"):
        pytest.importorskip("pxr")
    if ext in (".glb", ".gltf"):
        pytest.importorskip("pygltflib")
    with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = Path(tmp) / f"clip{ext}"
        try:
            written = mc.write(out, kclip)
        except PluginError:  # a MocapError too: the host's wrapping of an exception that escaped the writer
            raise
        except MocapError as exc:
            assert sorted(Path(tmp).iterdir()) == [], "a refused write left a file"
            assert "\n" not in str(exc)
            if ext in (".glb", ".gltf"):
                assert str(exc).startswith(f"{out}: "), exc
            return
        assert out in written
        back = mc.read(out)  # must not raise: the writer refuses what its reader would refuse
        assert back.num_joints >= 1 and np.all(np.isfinite(back.rotations))


#: Frames of a long clip whose last key time is exact in float32 (2^21 s at 30 fps).
_LONG = 30 * 2**21 + 1


def _two_keys(F: int, J: int = 2, interpolation: str = "linear", tangent: float = 0.0) -> KeyframedClip:
    """A two-key clip spanning ``F`` frames (cheap at any length: only the keys are held)."""
    sk = Skeleton(tuple(f"j{j}" for j in range(J)), np.arange(J) - 1, np.tile([0.0, 1.0, 0.0], (J, 1)))
    q, t = np.tile(rot.IDENTITY, (2, J, 1)), np.tile([0.0, 1.0, 0.0], (2, J, 1))
    cubic = interpolation == "cubic"
    return KeyframedClip(sk, 30.0, F, np.array([0, F - 1]), q, t, interpolation=interpolation,
                         rotation_tangents=np.zeros((2, 2, J, 4)) if cubic else None,
                         translation_tangents=np.full((2, 2, J, 3), tangent) if cubic else None)


@pytest.mark.parametrize("ext", [".glb", ".gltf"])
@pytest.mark.parametrize(("kclip", "memory", "message"), [
    (_two_keys(10**9 + 1), None, "the clip's last key is frame 1000000000: the glTF reader reads at most"),
    (_two_keys(_LONG), "1e9", "the glTF reader would refuse the file here: a timeline of 62914561 frames x 2 joints"),
    (_two_keys(10**8), None, "too long for float32 key times at 30 fps: key 1 (frame 99999999) would read back as "
                             "frame 99999997.5"),
    (_two_keys(2 * _LONG - 1, interpolation="cubic"), "1e15", "a CUBICSPLINE animation of 125829121 frames x 2 joints"),
    (_two_keys(5, interpolation="cubic", tangent=1e31), None, "translation tangents have a value beyond 1e+30"),
    (_two_keys(5, interpolation="cubic", tangent=3e38), None, "translation tangents have a value beyond 1e+30"),
])
def test_gltf_refuses_what_its_reader_refuses(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, ext: str,
                                              kclip: KeyframedClip, memory: str | None, message: str) -> None:
    """Each of these the reader would refuse (or read as non-finite): the writer refuses it, naming the output."""
    pytest.importorskip("pygltflib")
    if memory is not None:
        monkeypatch.setenv("MOCAPCOMPRESS_MEMORY_LIMIT", memory)
    out = tmp_path / f"clip{ext}"
    with pytest.raises(MocapError) as info:
        mc.write(out, kclip)
    text = str(info.value)
    assert text.startswith(f"{out}: ") and message in text, text
    assert "\n" not in text
    assert sorted(tmp_path.iterdir()) == []


@pytest.mark.parametrize("ext", [".glb", ".gltf"])
def test_gltf_long_sparse_and_cubic_clips_within_the_limits_read_back(tmp_path: Path, ext: str,
                                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("pygltflib")
    monkeypatch.setenv("MOCAPCOMPRESS_MEMORY_LIMIT", "1e15")
    for i, kclip in enumerate((_two_keys(_LONG), _two_keys(1000, interpolation="cubic", tangent=5.0))):
        out = tmp_path / f"c{i}{ext}"
        mc.write(out, kclip)
        back = mc.read(out)
        assert back.num_frames == kclip.num_frames
