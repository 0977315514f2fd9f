"""Error metrics of a sparse clip against the dense clip it came from."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from . import kinematics
from .model import Clip, KeyframedClip

__all__ = ["CompressionStats", "measure"]


@dataclass(frozen=True)
class CompressionStats:
    """How much a compression kept and how far its reconstruction strays.

    Distances are world-space joint position errors at every original frame,
    in scene units (``*_cm`` when the unit is known, ``*_pct`` of body height).
    """

    method: str
    num_frames: int
    num_keys: int
    key_percent: float
    body_height: float
    unit: float | None
    mean_error: float
    rms_error: float
    max_error: float
    worst_frame: int
    worst_joint: str

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def measure(clip: Clip, kclip: KeyframedClip, method: str) -> CompressionStats:
    """Compare ``kclip.sample()`` with ``clip`` at every original frame."""
    truth = kinematics.world_positions(clip)
    recon = kinematics.world_positions(kclip.sample())
    err = np.linalg.norm(recon - truth, axis=-1)  # (F, J)
    f, j = np.unravel_index(int(np.argmax(err)), err.shape)
    unit = clip.metadata.get("unit")
    return CompressionStats(
        method=method,
        num_frames=clip.num_frames,
        num_keys=kclip.num_keys,
        key_percent=100.0 * kclip.num_keys / clip.num_frames,
        body_height=kinematics.body_height(clip, truth),
        unit=None if unit is None else float(unit),
        mean_error=float(err.mean()),
        rms_error=float(np.sqrt(np.mean(err**2))),
        max_error=float(err.max()),
        worst_frame=int(f),
        worst_joint=clip.skeleton.names[j],
    )
