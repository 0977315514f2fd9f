"""Independent blocks of a long computation on the machine's second core.

NumPy's element-wise loops release the GIL, so two threads over two blocks run side by side:
saliency's Gaussian filters of a 200,000-frame clip take 0.75 s in two threads against 0.98 s in
one. Every block's result is computed exactly as it would be alone, and the results come back in
order, so the numbers are the same bits either way. Plain threads, one per block (a start and
join is ~0.06 ms): ``concurrent.futures`` would add ~4 ms of imports (``logging``) to every conversion.
"""

from __future__ import annotations

import os
import threading
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sized
from typing import Generic, TypeVar

__all__ = ["map_ahead", "cores"]

T = TypeVar("T")
R = TypeVar("R")


def cores() -> int:
    """The CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


class _Running(Generic[R]):
    """``fn(item)`` in a thread of its own; :meth:`result` waits for it (and raises what it raised)."""

    def __init__(self, fn: Callable[[T], R], item: T) -> None:
        self._value: list[R] = []
        self._error: list[BaseException] = []

        def run() -> None:
            try:
                self._value.append(fn(item))
            except BaseException as exc:  # handed to the caller at its item
                self._error.append(exc)

        self._thread = threading.Thread(target=run, name="mocapcompress-block", daemon=True)
        self._thread.start()

    def result(self) -> R:
        self._thread.join()
        if self._error:
            raise self._error[0]
        return self._value[0]


def map_ahead(fn: Callable[[T], R], items: Iterable[T], *, ahead: int = 1) -> Iterator[R]:
    """``fn(item)`` of each of ``items``, in order, with up to ``ahead`` later items computed meanwhile
    in threads (plainly in this thread on a single CPU, with ``ahead`` 0, or for fewer than two items).

    The items are drawn from ``items`` in this thread as room frees up, so at most ``ahead + 1`` are
    alive at once (a generator of large blocks stays bounded). An exception of ``fn`` is raised here,
    at its item.
    """
    if ahead < 1 or cores() < 2 or (isinstance(items, Sized) and len(items) < 2):
        yield from map(fn, items)
        return
    pending: deque[_Running[R]] = deque()
    for item in items:
        pending.append(_Running(fn, item))
        if len(pending) > ahead:
            yield pending.popleft().result()
    while pending:
        yield pending.popleft().result()
