"""Plain JSON values from what a clip's metadata holds (numpy scalars and arrays, tuples, NaN).

Writers put metadata such as ``compress:stats`` into their files as JSON (the glTF
``extras``, the sparse-BVH sidecar). That metadata is built by compression methods and
readers, so it holds numpy types that :func:`json.dumps` refuses, and non-finite
floats that strict JSON (``allow_nan=False``) has no spelling for.
"""

from __future__ import annotations

import math
from typing import Any, TypeAlias, overload

import numpy as np

__all__ = ["JSONValue", "json_value"]

#: What :func:`json.dumps` writes as it is.
JSONValue: TypeAlias = dict[str, "JSONValue"] | list["JSONValue"] | str | int | float | bool | None


@overload
def json_value(value: dict[Any, Any]) -> dict[str, JSONValue]: ...
@overload
def json_value(value: Any) -> JSONValue: ...


def json_value(value: Any) -> JSONValue:
    """``value`` as plain JSON types, for ``json.dumps(..., allow_nan=False)``.

    Parameters
    ----------
    value : Any
        Nested dicts, lists and tuples of numbers, strings, numpy scalars and arrays.

    Returns
    -------
    JSONValue
        Dicts with ``str`` keys, tuples and arrays as lists, numpy scalars as Python
        scalars, non-finite floats as ``None`` and anything else as its ``str``.
    """
    if isinstance(value, dict):
        return {str(k): json_value(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_value(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_value(value.tolist())
    if isinstance(value, np.generic):
        return json_value(value.item())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if value is None or isinstance(value, (bool, int, str)):
        return value
    return str(value)
