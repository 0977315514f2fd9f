"""Streaming key selection (compress/stream.py): same keys as the offline local method, bounded latency."""

from __future__ import annotations

import numpy as np
import pytest

import mocapcompress as mc
from mocapcompress import conversion
from mocapcompress.compression.stream import (
    StreamSelector,
    compress_stream,
    latency_frames,
    local_saliency_keys,
)
from mocapcompress.model import Clip
from mocapcompress.testing import make_clip


def _chunks(n: int, sizes: str, seed: int = 0) -> list[tuple[int, int]]:
    rng = np.random.default_rng(seed)
    out, f = [], 0
    while f < n:
        step = 1 if sizes == "one" else int(rng.integers(1, 90))
        out.append((f, min(n, f + step)))
        f += step
    return out


def _stream(clip: Clip, chunks: list[tuple[int, int]], **opts) -> list[np.ndarray]:
    gen = compress_stream(((clip.rotations[a:b], clip.translations[a:b]) for a, b in chunks), clip.skeleton,
                          clip.fps, metadata=clip.metadata, **opts)
    return list(gen)


def _check(clip: Clip, sizes: str, **opts) -> np.ndarray:
    chunks = _chunks(clip.num_frames, sizes)
    emitted = _stream(clip, chunks, **opts)
    assert len(emitted) == len(chunks) + 1
    keys = np.concatenate(emitted)
    offline = local_saliency_keys(clip, **opts)
    np.testing.assert_array_equal(keys, offline)
    # Latency: key k is emitted by the chunk that brings frame k + L, or earlier.
    L = latency_frames(clip.fps, opts.get("sigma", 0.05), opts.get("min_gap", 0.175))
    for i, ks in enumerate(emitted[:-1]):
        arrived = chunks[i][1]  # frames [0, arrived) have arrived
        assert np.all(ks + L < arrived), (i, ks, arrived, L)  # never before frame k + L is in
        holder = np.searchsorted([b for _, b in chunks], ks + L, side="right")  # the chunk bringing frame k + L
        assert np.all(holder == i)  # and by that very chunk
    # Only keys whose frame k + L never came are left for the end of the stream.
    assert np.all(emitted[-1] + L >= clip.num_frames)
    return keys


@pytest.mark.parametrize("sizes", ["one", "random"])
@pytest.mark.parametrize("fps, sigma, min_gap", [(60.0, 0.05, 0.175), (120.0, 0.03, 0.1), (30.0, 0.1, 0.0)])
def test_stream_equals_offline_and_latency_holds(sizes: str, fps: float, sigma: float, min_gap: float) -> None:
    clip = make_clip(frames=700, fps=fps, seed=3)
    keys = _check(clip, sizes, sigma=sigma, min_gap=min_gap)
    assert keys[0] == 0 and keys[-1] == 699 and keys.size > 4


def test_every_key_is_emitted_by_frame_k_plus_latency() -> None:
    clip = make_clip(frames=500, fps=60, seed=5)
    sel = StreamSelector(clip.skeleton, clip.fps, metadata=clip.metadata)
    L = sel.latency
    seen: dict[int, int] = {}
    for f in range(clip.num_frames):
        for k in sel.push(clip.rotations[f : f + 1], clip.translations[f : f + 1]):
            seen[int(k)] = f
    for k in sel.finish():
        seen[int(k)] = clip.num_frames - 1
    assert sorted(seen) == local_saliency_keys(clip).tolist()
    late = {k: f - k for k, f in seen.items() if k + L <= clip.num_frames - 1}
    assert late and max(late.values()) == L  # decided exactly when frame k + L arrives
    with pytest.raises(ValueError, match="ended"):
        sel.push(clip.rotations[:1], clip.translations[:1])


def test_latency_formula() -> None:
    # 120 fps, sigma 0.05 s (s = 6 frames), min_gap 0.175 s (21 frames): 2*20 + 1 + int(96.5) + int(48.5)
    assert latency_frames(120.0, 0.05, 0.175) == 40 + 1 + 96 + 48
    assert latency_frames(30.0, 0.1, 0.0) == 0 + 1 + 48 + 24


def test_angles_that_wrap_stream_identically() -> None:
    """A joint spinning through +-180 degrees: the unwrap state must carry over between chunks."""
    clip = make_clip(frames=400, fps=60, seed=1)
    from mocapcompress import rotations as rot

    spin = np.zeros((400, clip.num_joints, 3))
    spin[:, 1, 0] = np.linspace(0, 900, 400)  # 2.5 turns about Z
    r = rot.multiply(clip.rotations, rot.from_euler(spin, "ZYX"))
    spun = Clip(clip.skeleton, clip.fps, r, clip.translations, metadata=clip.metadata)
    _check(spun, "random")
    _check(spun, "one")


@pytest.mark.realdata
def test_stream_equals_offline_on_a_cmu_clip(shared_data) -> None:
    clip = conversion.read(shared_data / "bvh" / "05_06.bvh")
    _check(clip, "random")


def test_registered_as_a_compressor() -> None:
    clip = make_clip(frames=300, fps=60)
    kclip, _ = mc.compress(clip, "saliency-local", error_cap="off", steps=False)
    np.testing.assert_array_equal(kclip.keys, local_saliency_keys(clip))
