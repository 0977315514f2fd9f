"""The default compression on the CMU clips of ../shared/data/bvh: 3-5% of frames at 120 fps."""

from __future__ import annotations

import numpy as np
import pytest
from realdata import cmu_clips  # tests/realdata.py

import mocapcompress as mc
from mocapcompress.compression.methods.saliency import saliency_keys

pytestmark = pytest.mark.realdata

CMU = cmu_clips((".bvh",))


def test_the_manifest_lists_the_cmu_clips():
    assert len(CMU) >= 20 and "bvh/16_01_30fps.bvh" in CMU and "bvh/02_01_daz.bvh" in CMU


@pytest.mark.parametrize("name", CMU)
def test_default_keeps_three_to_five_percent_at_120_fps(shared_data, name):
    clip = mc.read(shared_data / name)
    keys = saliency_keys(clip)
    per_second = keys.size / clip.duration
    if abs(clip.fps - 120.0) < 0.1:
        assert 3.0 <= 100.0 * keys.size / clip.num_frames <= 5.0
    else:
        # Parameters are in seconds: other rates keep the keys per second of the 120 fps clips.
        assert 0.03 * 120.0 <= per_second <= 0.05 * 120.0
        assert 100.0 * keys.size / clip.num_frames > 5.0


def test_tolerance_and_ratio_on_a_real_clip(shared_data):
    clip = mc.read(shared_data / "bvh" / "02_01.bvh")
    kclip, stats = mc.compress(clip, tolerance="1%")
    assert stats.max_error_pct <= 1.0 + 1e-9
    kclip, stats = mc.compress(clip, ratio=0.04)
    assert stats.num_keys == round(0.04 * clip.num_frames)


def test_euler_orders_come_from_the_file(shared_data):
    from mocapcompress.compression.curves import joint_orders

    clip = mc.read(shared_data / "bvh" / "02_01_daz.bvh")
    orders = joint_orders(clip)
    assert orders[0] == "ZYX" and "ZXY" in orders[1:]
    assert np.isfinite(saliency_keys(clip)).all()
