"""The compressors that ship with the host, registered as an internal plugin."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..hookspecs import Compressor, hookimpl
from ..model import Clip


def _keep_all(clip: Clip) -> NDArray[np.int64]:
    return np.arange(clip.num_frames)


@hookimpl
def mocap_compressors() -> list[Compressor]:
    return [
        Compressor(
            name="none",
            select=_keep_all,
            rank=None,
            description="keep every frame (lossless reference)",
        ),
    ]
