"""Speed of the command line and of reading and converting long BVH captures, each as a ratio in one run.

    python benchmarks/bench_speed.py [--repeats 5] [--frames 200000] [--rows help,convert,read,large]

Every row is a side-by-side ratio measured in the same run (best of REPEATS
wall-clock runs of each side), so the machine's speed and load cancel out as
far as they can:

- ``help``: ``mocapcompress --help`` against ``python -c "import numpy"`` (both fresh processes);
- ``convert``: ``mocapcompress convert CLIP out.glb`` against ``python -c "import numpy"``; CLIP is
  the longest shared CMU BVH, ``../shared/data/bvh/01_03.bvh`` (4,511 frames; 94_01 is not shared);
- ``read``: a warm ``mocapcompress.read`` of a generated 10,000-frame, 31-joint BVH (96 channels,
  like the CMU conversions) against ``np.loadtxt`` of its motion block (in this process);
- ``large``: ``mocapcompress convert BIG.bvh out.glb`` with the defaults against ``np.loadtxt`` of
  BIG's motion block, BIG a FRAMES-frame dense BVH written by ``mocapcompress.write`` from
  ``mocapcompress.testing.make_clip`` on the same 31-joint skeleton, in a temporary folder;
- ``memory``: the peak RSS of that conversion (``wait4``'s ``ru_maxrss`` of the child) against the
  clip's float64 rotation + translation arrays, F * J * (4 + 3) * 8 bytes.

Prints a Markdown table with the targets of the speed issue.

``--baseline TREE`` also runs the ``help``, ``convert`` and ``read`` rows (and ``compress``: a warm
``compress()`` of CLIP with the defaults) on another source tree, e.g. a ``git archive`` of an
earlier commit unpacked in a temporary folder (``PYTHONPATH=TREE:TREE/plugins``, run outside the
checkout), interleaved with this tree's runs, and prints both with the ratio now / baseline:

    git archive 9f37c6c | tar -x -C /tmp/base
    python benchmarks/bench_speed.py --rows help,convert,read,compress --baseline /tmp/base
"""

from __future__ import annotations

import argparse
import io
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data"
CLIP = SHARED / "bvh" / "01_03.bvh"
#: row -> (what is measured, target ratio)
TARGETS = {
    "help": ("`mocapcompress --help` / `python -c \"import numpy\"`", 1.5),
    "convert": (f"`mocapcompress convert {CLIP.name} out.glb` / `import numpy`", 4.0),
    "read": ("warm `mc.read` of 10,000 x 31-joint BVH / `np.loadtxt` of its motion block", 1.2),
    "large": ("{frames:,}-frame BVH -> .glb (defaults) / `np.loadtxt` of the same file", 6.0),
    "memory": ("peak RSS of that conversion / the clip's float64 rotations + translations", 2.5),
}

#: A warm read and compress() in a fresh process of the tree on PYTHONPATH: best seconds of each, printed.
_WARM = """
import sys, time
import mocapcompress as mc
from mocapcompress.compression.pipeline import compress
path, repeats = sys.argv[1], int(sys.argv[2])
clip = mc.read(path)
compress(clip)
best_read = best_compress = float("inf")
for _ in range(repeats):
    t0 = time.perf_counter()
    clip = mc.read(path)
    t1 = time.perf_counter()
    compress(clip)
    t2 = time.perf_counter()
    best_read, best_compress = min(best_read, t1 - t0), min(best_compress, t2 - t1)
print(best_read, best_compress)
"""


def best(fn: Callable[[], object], repeats: int) -> float:
    """The shortest wall time of ``repeats`` runs of ``fn``, in seconds."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def tree_env(tree: Path | None) -> dict[str, str] | None:
    """The environment that imports mocapcompress and its plugins from ``tree`` (None: this checkout)."""
    return None if tree is None else {**os.environ, "PYTHONPATH": f"{tree}{os.pathsep}{tree / 'plugins'}"}


def warm(tree: Path | None, path: Path, repeats: int, cwd: Path) -> tuple[float, float]:
    """Best warm ``mc.read`` and ``compress()`` seconds of ``path`` in a fresh process of ``tree``."""
    out = subprocess.run([sys.executable, "-c", _WARM, str(path), str(repeats)], cwd=cwd, env=tree_env(tree),
                         check=True, capture_output=True, text=True).stdout.split()
    return float(out[0]), float(out[1])


def run(argv: list[str], cwd: Path, env: dict[str, str] | None = None) -> int:
    """Run ``argv`` to completion (output discarded); returns its peak RSS in bytes."""
    proc = subprocess.Popen(argv, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    # wait4 gives this child's own rusage; RUSAGE_CHILDREN would be the largest child so far.
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    err = proc.stderr.read().decode() if proc.stderr else ""
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)} failed ({proc.returncode}): {err}")
    return usage.ru_maxrss * 1024


def cli(*args: str) -> list[str]:
    """The console script, run by this interpreter (the same as ``mocapcompress ARGS``)."""
    return [sys.executable, "-c", "import sys; from mocapcompress.cli import main; sys.exit(main())", *args]


IMPORT_NUMPY = [sys.executable, "-c", "import numpy"]


def motion_block(path: Path) -> bytes:
    """The text after the ``Frame Time:`` line."""
    data = path.read_bytes()
    at = data.lower().index(b"frame time")
    return data[data.index(b"\n", at) + 1:]


def loadtxt(block: bytes) -> np.ndarray:
    return np.loadtxt(io.BytesIO(block), comments=None, ndmin=2)


def generated(folder: Path, frames: int) -> tuple[Path, int]:
    """A dense BVH of ``frames`` frames on a 31-joint skeleton; returns it and the clip's joint count."""
    import mocapcompress as mc
    from mocapcompress.testing import make_clip, make_skeleton

    sk = make_skeleton(chain=6, branches=5)  # 31 joints with channels + 5 end sites
    path = folder / f"generated_{frames}.bvh"
    mc.write(path, make_clip(frames=frames, fps=120.0, skeleton=sk), dense=True)
    return path, sk.num_joints


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--frames", type=int, default=200_000, help="frames of the large file")
    ap.add_argument("--rows", default="help,convert,read,large", help="which rows (large gives memory too)")
    ap.add_argument("--baseline", type=Path, help="another source tree to measure beside this one")
    args = ap.parse_args(argv)
    rows = args.rows.split(",")
    n = args.repeats
    if args.baseline is not None:
        compare(args.baseline.resolve(), [r for r in rows if r in ("help", "convert", "read", "compress")], n)
        return
    ratios: dict[str, tuple[float, str]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        if "help" in rows or "convert" in rows:
            t_numpy = best(lambda: run(IMPORT_NUMPY, folder), n)
        if "help" in rows:
            t_help = best(lambda: run(cli("--help"), folder), n)
            ratios["help"] = (t_help / t_numpy, f"{t_help:.3f} s / {t_numpy:.3f} s")
        if "convert" in rows:
            out = folder / "out.glb"
            t_conv = best(lambda: run(cli("convert", str(CLIP), str(out)), folder), n)
            ratios["convert"] = (t_conv / t_numpy, f"{t_conv:.3f} s / {t_numpy:.3f} s")
        if "read" in rows:
            import mocapcompress as mc

            path, _ = generated(folder, 10_000)
            block = motion_block(path)
            mc.read(path)  # warm: imports, plugin loading, the page cache
            t_read = best(lambda: mc.read(path), n)
            t_lt = best(lambda: loadtxt(block), n)
            ratios["read"] = (t_read / t_lt, f"{1e3 * t_read:.1f} ms / {1e3 * t_lt:.1f} ms")
        if "large" in rows:
            path, joints = generated(folder, args.frames)
            block = motion_block(path)
            t_lt = best(lambda: loadtxt(block), n)
            del block
            out = folder / "big.glb"
            runs = []
            for _ in range(n):
                start = time.perf_counter()
                rss = run(cli("-q", "convert", str(path), str(out)), folder)
                runs.append((time.perf_counter() - start, rss))
            t_big = min(t for t, _ in runs)
            peak = min(r for _, r in runs)
            arrays = args.frames * joints * (4 + 3) * 8
            ratios["large"] = (t_big / t_lt, f"{t_big:.2f} s / {t_lt:.2f} s")
            ratios["memory"] = (peak / arrays, f"{peak / 2**20:.0f} MiB / {arrays / 2**20:.0f} MiB")
    load = os.getloadavg()
    print(f"best of {n}; Python {sys.version.split()[0]}, NumPy {np.__version__}; {os.cpu_count()} cores; "
          f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} at the end\n")
    print("| row | ratio | target | meets | measured |")
    print("|-----|------:|-------:|:-----:|----------|")
    for key, (ratio, detail) in ratios.items():
        what, target = TARGETS[key]
        print(f"| {what.format(frames=args.frames)} | {ratio:.2f}x | <= {target:g}x | "
              f"{'yes' if ratio <= target else 'no'} | {detail} |")


def compare(baseline: Path, rows: list[str], n: int) -> None:
    """The rows on ``baseline`` and on this checkout, interleaved run by run, best of ``n`` each."""
    here = ROOT
    trees = {"baseline": baseline, "now": here}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)  # outside the checkout: the current folder would come first on sys.path
        cmds = {"numpy": IMPORT_NUMPY, "help": cli("--help"),
                "convert": cli("convert", str(CLIP), str(folder / "out.glb"))}
        wanted = ["numpy"] + [r for r in rows if r in ("help", "convert")]
        times = {(r, t): float("inf") for r in wanted for t in trees}
        for _ in range(n):
            for r in wanted:
                for t, tree in trees.items():
                    start = time.perf_counter()
                    run(cmds[r], folder, tree_env(tree))
                    times[(r, t)] = min(times[(r, t)], time.perf_counter() - start)
        if "read" in rows or "compress" in rows:  # three rounds per tree, alternating: load spikes hit both
            got = {t: (float("inf"), float("inf")) for t in trees}
            for _ in range(3):
                for t, tree in trees.items():
                    t_read, t_compress = warm(tree, CLIP, n, folder)
                    got[t] = (min(got[t][0], t_read), min(got[t][1], t_compress))
    load = os.getloadavg()
    print(f"best of {n}, runs interleaved; baseline {baseline}; load average {load[0]:.2f} {load[1]:.2f} "
          f"{load[2]:.2f} at the end\n")
    print("| row | baseline | now | now / baseline |")
    print("|-----|---------:|----:|---------------:|")
    for r in wanted:
        b, a = times[(r, "baseline")], times[(r, "now")]
        what = "`python -c \"import numpy\"`" if r == "numpy" else TARGETS[r][0]
        extra = "" if r == "numpy" else (f" ({b / times[('numpy', 'baseline')]:.2f}x and "
                                         f"{a / times[('numpy', 'now')]:.2f}x `import numpy`)")
        print(f"| {what} | {b:.3f} s | {a:.3f} s | {a / b:.2f}{extra} |")
    for r, i, what in (("read", 0, f"warm `mc.read` of {CLIP.name}"), ("compress", 1, f"warm `compress()` of "
                                                                                         f"{CLIP.name}, defaults")):
        if r in rows:
            b, a = got["baseline"][i], got["now"][i]
            print(f"| {what} | {1e3 * b:.0f} ms | {1e3 * a:.0f} ms | {a / b:.2f} |")


if __name__ == "__main__":
    main()
