"""The two scipy.ndimage filters the compressors use, in NumPy: the same values to the bit, without the import.

``scipy.ndimage`` costs about 0.1 s to import (it pulls in ``scipy.special``), more than the
saliency analysis of a typical clip takes, and every conversion with the default method
needed it. :func:`gaussian_filter1d` computes scipy's kernel and sums the taps in scipy's order
(outermost pair first), so the results are identical (the tests compare them); for large inputs,
where scipy's C loop is faster than the NumPy passes and its import is paid back, it calls scipy.
:func:`maximum_filter1d` is exact by nature (a maximum has no rounding).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["gaussian_filter1d", "gaussian_filters1d", "maximum_filter1d"]

#: Above this many elements, or this kernel radius, the Gaussian runs in scipy (same bits, about twice as
#: fast per element, and its import is paid back).
SCIPY_ABOVE = 2_000_000
SCIPY_RADIUS_ABOVE = 128


def gaussian_kernel(sigma: float) -> NDArray[np.float64]:
    """Normalised Gaussian weights, shape ``(2 r + 1,)`` with radius ``r = int(4 sigma + 0.5)`` (scipy's truncation)."""
    radius = int(4.0 * float(sigma) + 0.5)
    x = np.arange(-radius, radius + 1)
    phi = np.exp(-0.5 / (sigma * sigma) * x ** 2)
    return phi / phi.sum()


def gaussian_filter1d(values: NDArray[np.float64], sigma: float) -> NDArray[np.float64]:
    """Gaussian smoothing along the last axis, edges extended with the edge value.

    Same as ``scipy.ndimage.gaussian_filter1d(values, sigma, axis=-1, mode="nearest")``.

    Parameters
    ----------
    values : ndarray, shape (..., F)
    sigma : float
        Standard deviation in samples, positive.

    Returns
    -------
    ndarray, shape (..., F)
    """
    return gaussian_filters1d(values, (sigma,))[0]


def gaussian_filters1d(values: NDArray[np.float64], sigmas: Sequence[float]) -> list[NDArray[np.float64]]:
    """:func:`gaussian_filter1d` of ``values`` at each of ``sigmas``, in one pass over the data.

    Each output is what :func:`gaussian_filter1d` gives, to the bit: the filters share the pair
    sums ``x[i - j] + x[i + j]`` (the same operands at every scale, ``mode="nearest"``), and each
    adds its weighted pairs in its own order, outermost first. Saliency smooths at ``s`` and ``2 s``.

    Parameters
    ----------
    values : ndarray, shape (..., F)
    sigmas : sequence of float
        Standard deviations in samples, positive.

    Returns
    -------
    list of ndarray, shape (..., F) each
    """
    values = np.asarray(values, dtype=np.float64)
    radii = [int(4.0 * float(sigma) + 0.5) for sigma in sigmas]
    out: list[NDArray[np.float64] | None] = [None] * len(radii)
    shared = []
    for i, (sigma, r) in enumerate(zip(sigmas, radii, strict=True)):
        if values.size > SCIPY_ABOVE or r > SCIPY_RADIUS_ABOVE:
            from scipy import ndimage

            out[i] = np.asarray(ndimage.gaussian_filter1d(values, sigma, axis=-1, mode="nearest"))
        else:
            shared.append(i)
    if shared:
        for i, o in zip(shared, _numpy_filters(values, [sigmas[i] for i in shared], [radii[i] for i in shared]),
                        strict=True):
            out[i] = o
    return [o for o in out if o is not None]


def _numpy_filters(values: NDArray[np.float64], sigmas: list[float], radii: list[int]) -> list[NDArray[np.float64]]:
    """The NumPy branch of :func:`gaussian_filters1d`."""
    weights = [gaussian_kernel(sigma) for sigma in sigmas]
    R = max(radii)
    F = values.shape[-1]
    flat = values.reshape(-1, F)
    outs = [np.empty_like(flat) for _ in radii]
    # Rows are independent, and so are columns given their 2 R neighbours: blocks of a few rows and, for
    # long rows, a few thousand columns keep every pass in cache (2x, and the per-frame cost stays flat).
    cols = min(F, max(1, _BLOCK - 2 * R))
    rows = max(1, _BLOCK // (cols + 2 * R))
    for lo in range(0, flat.shape[0], rows):
        padded = np.concatenate([np.repeat(flat[lo:lo + rows, :1], R, axis=-1), flat[lo:lo + rows],
                                 np.repeat(flat[lo:lo + rows, -1:], R, axis=-1)], axis=-1)
        for c0 in range(0, F, cols):
            c1 = min(F, c0 + cols)
            for o, block in zip(outs, _smooth_padded(padded[:, c0:c1 + 2 * R], weights, radii, R), strict=True):
                o[lo:lo + rows, c0:c1] = block
    return [o.reshape(values.shape) for o in outs]


#: Samples per block of rows and columns in gaussian_filter1d.
_BLOCK = 32768


def _smooth_padded(padded: NDArray[np.float64], weights: list[NDArray[np.float64]], radii: list[int],
                   R: int) -> list[NDArray[np.float64]]:
    """The Gaussians of each row of ``padded`` ``(M, n + 2 R)`` (``R`` samples of context each side) with
    ``weights`` of ``radii`` (at most ``R``), shape ``(M, n)`` each."""
    F = padded.shape[-1] - 2 * R
    centre = padded[:, R:R + F]
    outs = [centre * w[r] for w, r in zip(weights, radii, strict=True)]
    pair = np.empty_like(outs[0])
    scaled = np.empty_like(pair) if len(radii) > 1 else pair
    for j in range(R, 0, -1):  # symmetric taps: (left + right) * weight, the outermost pair first
        np.add(padded[:, R - j:R - j + F], padded[:, R + j:R + j + F], out=pair)
        users = [f for f, r in enumerate(radii) if r >= j]
        for n, f in enumerate(users):
            if n == len(users) - 1:  # the last filter of this pair may scale it in place
                pair *= weights[f][radii[f] + j]
                outs[f] += pair
            else:
                np.multiply(pair, weights[f][radii[f] + j], out=scaled)
                outs[f] += scaled
    return outs


def maximum_filter1d(values: NDArray[Any], size: int) -> NDArray[Any]:
    """Running maximum over windows of ``size`` samples of a 1-D array, zero beyond the ends.

    Same as ``scipy.ndimage.maximum_filter1d(values, size, mode="constant", cval=0)``: output
    ``i`` is the maximum of ``values[i - size // 2 : i - size // 2 + size]``. Blocks of ``size``
    with prefix and suffix maxima (van Herk / Gil-Werman), so the cost does not grow with ``size``.

    Parameters
    ----------
    values : ndarray, shape (F,)
    size : int
        Window length, at least 1.

    Returns
    -------
    ndarray, shape (F,), the dtype of ``values``
    """
    values = np.asarray(values)
    if size < 1:
        raise ValueError(f"size must be at least 1, got {size}")
    F = values.size
    if F == 0:
        return values.copy()
    # A window wider than 2F + 1 covers the whole array and zeros beyond, for every i: as that one does.
    size = min(int(size), 2 * F + 1)
    left = size // 2
    # Window i covers padded[i : i + size] once ``left`` zeros are put in front.
    n = -(-(F + size - 1) // size) * size
    padded = np.zeros(n + size, dtype=values.dtype)
    padded[left:left + F] = values
    blocks = padded[:n].reshape(-1, size)
    prefix = np.maximum.accumulate(blocks, axis=1).ravel()
    suffix = np.maximum.accumulate(blocks[:, ::-1], axis=1)[:, ::-1].ravel()
    i = np.arange(F)
    # [i, i + size - 1] spans at most two blocks: the suffix of i's block and the prefix up to i + size - 1.
    return np.maximum(suffix[i], prefix[i + size - 1])
