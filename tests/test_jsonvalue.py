"""Plain JSON values from clip metadata (mocapcompress.jsonvalue)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from mocapcompress.jsonvalue import json_value


def test_numpy_tuples_and_non_finite_become_plain_json() -> None:
    value = {
        "n": np.int64(3),
        "x": np.float32(0.5),
        "ok": np.bool_(True),
        "errors": np.array([1.0, np.nan]),
        "pair": (1, np.inf),
        2: None,
        "path": Path("a/b"),
    }
    got = json_value(value)
    assert got == {"n": 3, "x": 0.5, "ok": True, "errors": [1.0, None], "pair": [1, None], "2": None, "path": "a/b"}
    assert isinstance(got, dict) and type(got["n"]) is int and type(got["ok"]) is bool
    json.dumps(got, allow_nan=False)


def test_plain_values_are_kept() -> None:
    plain: list[object] = ["s", 1, 1.5, True, None, [], {}]
    for v in plain:
        assert json_value(v) == v
