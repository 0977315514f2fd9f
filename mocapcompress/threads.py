"""Independent blocks of a long computation on the machine's second core.

NumPy's element-wise loops release the GIL, so two threads over two blocks run side by side:
saliency's Gaussian filters of a 200,000-frame clip take 0.75 s in two threads against 0.98 s in
one. Every block's result is computed exactly as it would be alone, and the results come back in
order, so the numbers are the same bits either way.
"""

from __future__ import annotations

import os
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from typing import TypeVar

__all__ = ["map_ahead", "cores"]

T = TypeVar("T")
R = TypeVar("R")


def cores() -> int:
    """The CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


def map_ahead(fn: Callable[[T], R], items: Iterable[T], *, ahead: int = 2) -> Iterator[R]:
    """``fn(item)`` of each of ``items``, in order, with up to ``ahead`` items computed ahead by a second
    thread (plainly in this one on a single CPU, or with ``ahead`` 0).

    The items are drawn from ``items`` in this thread as room frees up, so at most ``ahead + 1`` are
    alive at once (a generator of large blocks stays bounded). An exception of ``fn`` is raised here,
    at its item.
    """
    if ahead < 1 or cores() < 2:
        yield from map(fn, items)
        return
    with ThreadPoolExecutor(2) as pool:
        pending: deque[Future[R]] = deque()
        for item in items:
            pending.append(pool.submit(fn, item))
            if len(pending) > ahead:
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()
