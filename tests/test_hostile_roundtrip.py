"""Item 9 of "Hostile and odd input": every output a write reports as written reads back.

Generated clips with extreme values (1e30 translations, 1e300, tiny and huge scales, long chains):
a writer either refuses the clip with a MocapError before writing, or the project's own reader
reads what it wrote. glTF is left out while its writer is being rewritten (docs/hardening.md).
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
from mocapcompress.errors import MocapError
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


@pytest.mark.parametrize("ext", [".bvh", ".usda", ".usdc"])
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True,
          database=None)
@given(kclip=clips())
def test_every_written_output_reads_back(ext: str, kclip: KeyframedClip) -> None:
    if ext != ".bvh":
        pytest.importorskip("pxr")
    with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = Path(tmp) / f"clip{ext}"
        try:
            written = mc.write(out, kclip)
        except MocapError:
            assert sorted(Path(tmp).iterdir()) == [], "a refused write left a file"
            return
        assert written[0] == out
        back = mc.read(out)  # must not raise: the writer refuses what its reader would refuse
        assert back.num_joints >= 1 and np.all(np.isfinite(back.rotations))
