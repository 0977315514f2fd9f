"""Conversions of the shared CMU clips write exactly the bytes recorded in tests/golden/outputs.tsv.

The list was recorded before the compression pipeline was restructured (issue: one pipeline,
one reference); a change that alters what any of these conversions writes must re-record it
on purpose (``python tests/golden/outputs.py --write``) and say why in its commit. On a CPU
class other than the recording's the bytes are not compared, the content (key frames and
value sums within 1e-6) is: see tests/golden/outputs.py.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "golden"))
import outputs as golden  # noqa: E402

pytestmark = pytest.mark.realdata

HEADER, RECORDED = golden.read_list() if golden.LIST.is_file() else ({}, {})


def test_the_list_covers_every_case():
    assert set(golden.cases()) == set(RECORDED), "re-record tests/golden/outputs.tsv: the cases changed"
    assert len(RECORDED) >= 6 * 30


@pytest.mark.parametrize("case", sorted(RECORDED), ids=lambda c: f"{Path(c[0]).name}-{c[1]}-{c[2][1:]}")
def test_output_bytes_are_unchanged(case, tmp_path):
    clip, setting, suffix = case
    got = list(golden.convert_case(clip, setting, suffix, tmp_path))
    want = RECORDED[case]
    assert [g[0] for g in got] == [w[0] for w in want], "a different set of files was written"
    same_usd = golden.usd_version() == HEADER.get("usd-core")
    # Bytes are exact only on the CPU class that recorded them (see tests/golden/outputs.py)
    same_cpu = golden.cpu_class() == HEADER.get("cpu")
    for (role, sha, text, keys, sums), (_, want_sha, want_text, want_keys, want_sums) in zip(got, want):
        if role == "main":
            assert keys == want_keys, f"{role}: the key frames changed"
            assert golden.same_content(sums, want_sums), f"{role}: the values changed ({sums} != {want_sums})"
        if not same_cpu:
            continue  # another CPU class rounds in the last bit: the content above is what can be compared
        if text and not same_usd:  # another usd-core encodes .usdc differently: compare the layer's content
            assert text == want_text, f"{role}: the USD layer's content changed"
        else:
            assert sha == want_sha, f"{role}: the bytes changed"


def test_same_content_is_a_tolerance_not_equality():
    a = "1.0,2.0,3.0,4.0,5.0,6.0,7.0,8.0"
    assert golden.same_content(a, "1.0000001,2.0,3.0,4.0,5.0,6.0,7.0,8.0")
    assert not golden.same_content(a, "1.00001,2.0,3.0,4.0,5.0,6.0,7.0,8.0")
    assert not golden.same_content(a, "1.0,2.0")
