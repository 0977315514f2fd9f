"""``none``: every frame a key (the lossless reference other methods are measured against)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mocapcompress.host.hookspecs import Compressor, hookimpl
from mocapcompress.model import Clip

__all__ = ["keep_all"]


def keep_all(clip: Clip) -> NDArray[np.int64]:
    """Every frame of ``clip``, shape (F,)."""
    return np.arange(clip.num_frames)


@hookimpl
def mocap_compressors() -> list[Compressor]:
    return [Compressor(name="none", select=keep_all, description="keep every frame (lossless reference)")]
