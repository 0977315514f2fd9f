"""Shared USD helpers: the lazy ``pxr`` import and TRS <-> matrix conversion.

USD matrices are row-vector (``v' = v M``): the upper 3x3 block's row ``i`` is
the image of basis vector ``e_i`` and row 3 holds the translation. So a USD
matrix ``M`` is the transpose of the column-vector matrix ``T R S`` that the
model (and glTF) use; both describe the same transform.
"""

from __future__ import annotations

from types import ModuleType

import numpy as np
from numpy.typing import NDArray

from mocapcompress import rotations as rot
from mocapcompress.errors import MissingDependencyError

__all__ = ["pxr_modules", "trs_to_matrices", "matrices_to_trs", "SHEAR_TOLERANCE"]

# Largest |R^T R - I| accepted when splitting a joint matrix into T, R, S.
SHEAR_TOLERANCE = 1e-4


def pxr_modules() -> dict[str, ModuleType]:
    """Import the ``pxr`` modules the plugin uses, or raise MissingDependencyError."""
    try:
        from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdSkel, UsdUtils, Vt
    except ImportError:
        raise MissingDependencyError("usd-core", "usd", "USD input/output") from None
    return {"Gf": Gf, "Sdf": Sdf, "Tf": Tf, "Usd": Usd, "UsdGeom": UsdGeom, "UsdSkel": UsdSkel,
            "UsdUtils": UsdUtils, "Vt": Vt}


def trs_to_matrices(
    translations: NDArray[np.float64],
    rotations: NDArray[np.float64],
    scales: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """USD (row-vector) 4x4 matrices from local TRS components.

    Parameters
    ----------
    translations : ndarray, shape (..., 3)
    rotations : ndarray, shape (..., 4)
        ``xyzw`` unit quaternions.
    scales : ndarray, shape (..., 3), optional

    Returns
    -------
    ndarray, shape (..., 4, 4)
    """
    linear = rot.to_matrix(rotations)  # column-vector R
    if scales is not None:
        linear = linear * scales[..., None, :]  # R @ diag(S)
    out = np.zeros(translations.shape[:-1] + (4, 4))
    out[..., :3, :3] = np.swapaxes(linear, -1, -2)
    out[..., 3, :3] = translations
    out[..., 3, 3] = 1.0
    return out


def matrices_to_trs(
    matrices: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float]:
    """Split USD (row-vector) matrices into translation, rotation and scale.

    A reflection (negative determinant) is put into the scales by negating all
    three, which turns the uniform ``(-1, -1, -1)`` scale UsdSkel files use
    back into exactly that scale.

    Parameters
    ----------
    matrices : ndarray, shape (..., 4, 4)

    Returns
    -------
    translations : ndarray, shape (..., 3)
    rotations : ndarray, shape (..., 4)
    scales : ndarray, shape (..., 3)
    shear : float
        Largest deviation of the rotation part from orthonormal; above
        :data:`SHEAR_TOLERANCE` the matrix is not a TRS transform.
    """
    m = np.asarray(matrices, np.float64)
    translations = m[..., 3, :3].copy()
    rows = m[..., :3, :3]
    scales = np.linalg.norm(rows, axis=-1)
    if np.any(scales == 0.0):
        return translations, np.broadcast_to(rot.IDENTITY, m.shape[:-2] + (4,)).copy(), scales, np.inf
    linear = np.swapaxes(rows / scales[..., :, None], -1, -2)  # column-vector R
    flip = np.linalg.det(linear) < 0.0
    scales = np.where(flip[..., None], -scales, scales)
    linear = np.where(flip[..., None, None], -linear, linear)
    ident = np.swapaxes(linear, -1, -2) @ linear - np.eye(3)
    shear = float(np.max(np.abs(ident))) if ident.size else 0.0
    return translations, rot.from_matrix(linear), scales, shear
