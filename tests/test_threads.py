"""map_ahead: blocks on a second thread give what one thread gives, in order, bounded (issue 18)."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from mocapcompress import threads
from mocapcompress.compression import budget
from mocapcompress.compression.methods import saliency
from mocapcompress.metrics import Reference
from mocapcompress.testing import make_clip


def test_results_come_back_in_order_with_few_items_alive(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(threads, "cores", lambda: 2)
    drawn, alive, most = [], [0], [0]
    lock = threading.Lock()

    def items():
        for i in range(40):
            drawn.append(i)
            yield i

    def slow(i: int) -> int:
        with lock:
            alive[0] += 1
            most[0] = max(most[0], alive[0])
        result = int(np.sum(np.arange(20_000) % (i + 1)))
        with lock:
            alive[0] -= 1
        return result

    got, drawn_at = [], []
    for r in threads.map_ahead(slow, items(), ahead=2):  # three at once at most
        got.append(r)
        drawn_at.append(len(drawn))
    assert got == [int(np.sum(np.arange(20_000) % (i + 1))) for i in range(40)]
    assert most[0] <= 3
    assert all(n <= i + 3 for i, n in enumerate(drawn_at))  # item i, and at most 2 ahead of it, drawn


def test_an_error_is_raised_at_its_item(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(threads, "cores", lambda: 2)

    def fail_at_3(i: int) -> int:
        if i == 3:
            raise ValueError("item 3")
        return i

    out = []
    with pytest.raises(ValueError, match="item 3"):
        for r in threads.map_ahead(fail_at_3, range(10)):
            out.append(r)
    assert out == [0, 1, 2]


@pytest.mark.parametrize("cpus", [1, 2])
def test_saliency_and_the_error_cap_are_the_same_bits_on_one_or_two_cores(cpus: int,
                                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    clip = make_clip(frames=30_000)  # several blocks of curves and of the cap's frames
    want = saliency.saliency_analysis(clip)
    ref = Reference(clip)
    keys = want.keys
    want_cap = budget._Segments(ref).evaluate(keys[:-1], keys[1:])
    monkeypatch.setattr(threads, "cores", lambda: cpus)
    got = saliency.saliency_analysis(clip)
    got_cap = budget._Segments(ref).evaluate(keys[:-1], keys[1:])
    assert np.array_equal(got.keys, want.keys) and np.array_equal(got.candidates, want.candidates)
    assert got.importance.tobytes() == want.importance.tobytes()
    assert got_cap[0].tobytes() == want_cap[0].tobytes() and np.array_equal(got_cap[1], want_cap[1])
