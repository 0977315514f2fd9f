"""Named scratch arrays kept from one block of a long computation to the next.

A block's temporaries, made afresh for every block, come from pages the kernel zeroes on first
touch: glibc maps large allocations on their own and gives them back as they are freed (its trim
threshold follows the largest freed allocation), so every block faults its pages in again. On a
200,000-frame clip that cost as much as the arithmetic (the BVH reader's Euler to quaternion step:
125,000 page faults, ~0.3 s; forward kinematics' first pass). Blocks of one shape share them.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["Scratch"]


class Scratch:
    """Arrays by name, reused while the shape asked for stays the same (contents undefined between uses)."""

    def __init__(self) -> None:
        self._arrays: dict[str, NDArray[np.float64]] = {}

    def get(self, name: str, shape: tuple[int, ...]) -> NDArray[np.float64]:
        """The float64 array ``name`` of ``shape``, C-contiguous."""
        a = self._arrays.get(name)
        if a is None or a.shape != shape:
            a = self._arrays[name] = np.empty(shape)
        return a
