"""Speed of the compressors on generated clips of 31 joints, and how it grows with length.

Run::

    python benchmarks/bench_compress.py            # 800, 1k, 10k, 100k frames
    python benchmarks/bench_compress.py --quick    # 800, 1k, 10k only

Targets (issue 3): saliency under 10 ms on 800 frames x 31 joints; its
per-frame cost flat (within 1.3x) from 1k to 100k frames; ``decimate`` and
the ``tolerance`` mode O(F log F) in practice, i.e. per-frame cost growing
no faster than log F. Times are the best of a few runs of key selection only
(``mocapcompress.compression.pipeline.select``), not the error measurement, in CPU time
of this process (``time.process_time``).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from _common import best  # benchmarks/_common.py: scripts run from this folder

from mocapcompress.compression.pipeline import select
from mocapcompress.testing import make_clip, make_skeleton


def best_cpu(fn, repeat: int) -> float:
    # CPU time of this process: the machine is shared, and wall time then
    # mostly measures the other processes.
    return best(fn, repeat, clock=time.process_time)

CASES = [
    ("saliency", {}),
    ("uniform", {"ratio": 0.04}),
    ("curve-simplify", {"ratio": 0.04}),
    ("decimate", {"ratio": 0.04}),
    ("saliency", {"ratio": 0.08}),
    ("saliency", {"tolerance": "1%"}),
]


def clip_of(frames: int):
    """A 31-joint clip (root + 5 chains of 5 joints and an end site) at 120 fps."""
    return make_clip(frames=frames, fps=120.0, seed=1, skeleton=make_skeleton(chain=5, branches=5))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="skip the 100k-frame clip")
    args = parser.parse_args()
    sizes = [800, 1_000, 10_000] + ([] if args.quick else [100_000])
    clips = {F: clip_of(F) for F in sizes}
    print(f"{'method':<16} {'mode':<16}" + "".join(f"{F:>12,}" for F in sizes) + "   us/frame 1k -> last   growth   log-growth")
    for method, opts in CASES:
        mode = ", ".join(f"{k}={v}" for k, v in opts.items()) or "own keys"
        cells, per_frame = [], {}
        for F in sizes:
            repeat = 5 if F <= 10_000 else 2
            t = best_cpu(lambda: select(clips[F], method, **dict(opts)), repeat)
            per_frame[F] = t / F
            cells.append(f"{1000 * t:10.2f}ms")
        first, last = per_frame[1_000], per_frame[sizes[-1]]
        log_growth = math.log(sizes[-1]) / math.log(1_000)
        print(f"{method:<16} {mode:<16}" + "".join(f"{c:>12}" for c in cells)
              + f"   {1e6 * first:7.2f} -> {1e6 * last:7.2f}   {last / first:5.2f}x   (log F: {log_growth:.2f}x)")
    keys = select(clips[800], "saliency")[0]
    print(f"\nsaliency keeps {keys.size} of 800 frames ({100 * keys.size / 800:.1f}%) on the generated clip")
    print(f"numpy {np.__version__}")


if __name__ == "__main__":
    main()
