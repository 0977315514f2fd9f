"""Conversions of the shared CMU clips write exactly the bytes recorded in tests/golden/outputs.tsv.

The list was recorded before the compression pipeline was restructured (issue: one pipeline,
one reference); a change that alters what any of these conversions writes must re-record it
on purpose (``python tests/golden/outputs.py --write``) and say why in its commit.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "golden"))
import outputs as golden  # noqa: E402

pytestmark = pytest.mark.realdata

RECORDED_USD, RECORDED = golden.read_list() if golden.LIST.is_file() else ("", {})


def test_the_list_covers_every_case():
    assert set(golden.cases()) == set(RECORDED), "re-record tests/golden/outputs.tsv: the cases changed"
    assert len(RECORDED) >= 6 * 30


@pytest.mark.parametrize("case", sorted(RECORDED), ids=lambda c: f"{Path(c[0]).name}-{c[1]}-{c[2][1:]}")
def test_output_bytes_are_unchanged(case, tmp_path):
    clip, setting, suffix = case
    got = list(golden.convert_case(clip, setting, suffix, tmp_path))
    want = RECORDED[case]
    assert [g[0] for g in got] == [w[0] for w in want], "a different set of files was written"
    same_usd = golden.usd_version() == RECORDED_USD
    for (role, sha, text), (_, want_sha, want_text) in zip(got, want):
        if text and not same_usd:  # another usd-core encodes .usdc differently: compare the layer's content
            assert text == want_text, f"{role}: the USD layer's content changed"
        else:
            assert sha == want_sha, f"{role}: the bytes changed"
