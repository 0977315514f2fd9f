"""Checks against usd-core itself: UsdSkel's own joint positions and all registered UsdValidation validators.

Used by the tests and benchmarks as the reference; thin wrappers over pxr on purpose.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

__all__ = ["usdskel_positions", "validation_errors"]


def usdskel_positions(path: Path, skeleton: str, times: list[float | None]) -> NDArray[np.float64]:
    """Skeleton-space joint positions UsdSkel computes at ``times`` (None = default), shape (N, J, 3)."""
    from pxr import Usd, UsdSkel

    stage = Usd.Stage.Open(str(path))
    cache = UsdSkel.Cache()
    predicate = Usd.TraverseInstanceProxies()
    for prim in Usd.PrimRange(stage.GetPseudoRoot(), predicate):
        if prim.IsA(UsdSkel.Root):
            cache.Populate(UsdSkel.Root(prim), predicate)
    query = cache.GetSkelQuery(UsdSkel.Skeleton(stage.GetPrimAtPath(skeleton)))
    out = []
    for t in times:
        code = Usd.TimeCode.Default() if t is None else Usd.TimeCode(t)
        out.append(np.asarray(query.ComputeJointSkelTransforms(code), np.float64)[:, 3, :3])
    return np.stack(out)


def validation_errors(path: Path) -> list[str]:
    """Every error (not warning) from all validators registered with usd-core's UsdValidation."""
    from pxr import Usd, UsdValidation

    registry = UsdValidation.ValidationRegistry()
    context = UsdValidation.ValidationContext(registry.GetOrLoadAllValidators())
    errors = context.Validate(Usd.Stage.Open(str(path)))
    return [
        f"{e.GetName()}: {e.GetMessage()}" for e in errors if e.GetType() == UsdValidation.ValidationErrorType.Error
    ]
