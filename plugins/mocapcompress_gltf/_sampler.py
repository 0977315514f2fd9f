"""Evaluating glTF animation samplers (LINEAR, STEP, CUBICSPLINE) at arbitrary times, vectorised."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mocapcompress import rotations as rot

__all__ = ["INTERPOLATIONS", "evaluate"]

INTERPOLATIONS = ("LINEAR", "STEP", "CUBICSPLINE")


def evaluate(
    inputs: NDArray[np.float64], outputs: NDArray[np.float64], interpolation: str, t: NDArray[np.float64],
    rotation: bool,
) -> NDArray[np.float64]:
    """Values of one sampler at times ``t``.

    Parameters
    ----------
    inputs : ndarray, shape (K,)
        Key times, strictly increasing.
    outputs : ndarray, shape (K, C), or (3K, C) for CUBICSPLINE
        Key values; CUBICSPLINE stores ``in-tangent, value, out-tangent`` per key.
    interpolation : {"LINEAR", "STEP", "CUBICSPLINE"}
    t : ndarray, shape (N,)
        Sample times; before the first key the first value holds, after the last the last.
    rotation : bool
        Quaternion output: LINEAR uses slerp, CUBICSPLINE results are normalized.

    Returns
    -------
    ndarray, shape (N, C)
    """
    K = inputs.shape[0]
    if interpolation == "CUBICSPLINE":
        triples = outputs.reshape(K, 3, -1)
        a, v, b = triples[:, 0], triples[:, 1], triples[:, 2]
    else:
        v = outputs
    if K == 1:
        out = np.repeat(v[:1], t.shape[0], axis=0)
        return rot.normalize(out) if rotation else out
    tc = np.clip(t, inputs[0], inputs[-1])
    i0 = np.clip(np.searchsorted(inputs, tc, side="right") - 1, 0, K - 2)
    i1 = i0 + 1
    dt = inputs[i1] - inputs[i0]
    u = np.clip((tc - inputs[i0]) / dt, 0.0, 1.0)
    if interpolation == "STEP":
        # The value of the key at or before t; the very last key from its own time on.
        idx = np.where(tc >= inputs[-1], K - 1, i0)
        return v[idx]
    if interpolation == "LINEAR":
        if rotation:
            return rot.slerp(rot.normalize(v[i0]), rot.normalize(v[i1]), u)
        return v[i0] + (v[i1] - v[i0]) * u[:, None]
    # Cubic Hermite with tangents scaled by the segment's duration (glTF 2.0, Appendix C).
    u2, u3 = u * u, u * u * u
    h00 = 2 * u3 - 3 * u2 + 1
    h10 = u3 - 2 * u2 + u
    h01 = -2 * u3 + 3 * u2
    h11 = u3 - u2
    out = (
        h00[:, None] * v[i0]
        + (h10 * dt)[:, None] * b[i0]
        + h01[:, None] * v[i1]
        + (h11 * dt)[:, None] * a[i1]
    )
    return rot.normalize(out) if rotation else out
