"""Speed of the command line and of reading and converting long BVH captures, each as a ratio in one run.

    python benchmarks/bench_speed.py [--repeats 5] [--frames 200000] [--rows help,convert,read,large]
                                     [--large-repeats N]

Every row is a side-by-side ratio measured in the same run (best of REPEATS
wall-clock runs of each side; the ``help`` and ``convert`` runs alternate with
``import numpy`` round by round), so the machine's speed and load cancel out as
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
  clip's float64 rotation + translation arrays, F * J * (4 + 3) * 8 bytes;
- ``blender`` (only when asked for, ~20 s a run): Blender importing ``01_01.bvh`` (2,751 frames),
  decimating its F-curves to 4% of their keys and exporting a GLB (``benchmarks/blender_pipeline.py``,
  under ``xvfb-run``: Decimate is a Graph Editor operator and needs a window) against
  ``mocapcompress convert 01_01.bvh out.glb``, both whole processes; the ratio is Blender's time over
  ours (higher is better). Needs ``blender`` and ``xvfb-run`` (Debian: ``apt-get install blender xvfb
  python3-numpy``, Blender 3.4; the issue's 22-25 s were Blender 5.2).

BIG is written by a child process, and ``np.loadtxt`` of it runs in a child too (timed inside it,
alternating with the conversions), so this process never holds anything of BIG's size: a child's
``ru_maxrss`` starts at its parent's high-water mark (the exec after ``vfork`` records the shared
memory's peak), which would otherwise be reported as the conversion's. The ``large`` rows run
before the ``read`` row for the same reason, and the table prints this process's own peak at the
time. The conversion child times its read, compression and write (``conversion._read_with``,
``compress`` and ``_write`` wrapped) and the table gives that split, with each stage's page faults
(``ru_minflt``: on this VM a fresh page costs about as much as the work done on it);
``--large-repeats`` sets how many conversions (default ``--repeats``; one takes minutes).

The children run with their bytecode cached (``PYTHONPYCACHEPREFIX`` in a temporary folder, and
``PYTHONDONTWRITEBYTECODE`` unset), as an installed package runs: best-of-N then excludes the one
run that compiled our modules, as numpy's own come precompiled.

Prints a Markdown table with the targets of the speed issue, and ``python -c pass`` (the bare
interpreter start): in a venv with an editable install (``pip install -e``) a ``.pth`` finder runs at
every start, ~11 ms of imports the ``import numpy`` baseline pays too (see :func:`editable_finder`),
so the ``help`` and ``convert`` ratios come out lower there than in a ``pip install .`` venv.

``--baseline TREE`` also runs the ``help``, ``convert`` and ``read`` rows (and ``compress``: a warm
``compress()`` of CLIP with the defaults) on another source tree, e.g. a ``git archive`` of an
earlier commit unpacked in a temporary folder (``PYTHONPATH=TREE:TREE/plugins``, run outside the
checkout), interleaved with this tree's runs, and prints both with the ratio now / baseline:

    git archive 9f37c6c | tar -x -C /tmp/base
    python benchmarks/bench_speed.py --rows help,convert,read,compress --baseline /tmp/base
"""

from __future__ import annotations

import argparse
import atexit
import io
import json
import os
import resource
import shutil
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
    "blender": ("Blender: import + decimate to 4% + glTF export of 01_01.bvh / `mocapcompress convert` of it", 50.0),
}
#: Rows whose ratio must reach the target rather than stay under it.
AT_LEAST = {"blender"}
BLENDER_CLIP = SHARED / "bvh" / "01_01.bvh"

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


#: Compiled modules for the children, kept across their runs: an installed package has its .pyc files
#: (pip compiles them), but a checkout run with PYTHONDONTWRITEBYTECODE=1 (set on this machine) would
#: compile every module of ours on every start, ~0.2 s of a convert, while numpy's come precompiled.
_PYCACHE = tempfile.mkdtemp(prefix="bench-speed-pycache-")
atexit.register(shutil.rmtree, _PYCACHE, True)


def child_env(extra: dict[str, str] | None = None) -> dict[str, str]:
    """The children's environment: bytecode written to and read from :data:`_PYCACHE`, plus ``extra``."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPYCACHEPREFIX"] = _PYCACHE
    return {**env, **(extra or {})}


def tree_env(tree: Path | None) -> dict[str, str]:
    """The environment that imports mocapcompress and its plugins from ``tree`` (None: this checkout)."""
    return child_env(None if tree is None else {"PYTHONPATH": f"{tree}{os.pathsep}{tree / 'plugins'}"})


def warm(tree: Path | None, path: Path, repeats: int, cwd: Path) -> tuple[float, float]:
    """Best warm ``mc.read`` and ``compress()`` seconds of ``path`` in a fresh process of ``tree``."""
    out = subprocess.run([sys.executable, "-c", _WARM, str(path), str(repeats)], cwd=cwd, env=tree_env(tree),
                         check=True, capture_output=True, text=True).stdout.split()
    return float(out[0]), float(out[1])


def run(argv: list[str], cwd: Path, env: dict[str, str] | None = None) -> int:
    """Run ``argv`` to completion (output discarded); returns its peak RSS in bytes."""
    proc = subprocess.Popen(argv, cwd=cwd, env=env or child_env(), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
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
BARE_START = [sys.executable, "-c", "pass"]


def editable_finder() -> str | None:
    """The editable install's import hook this interpreter runs at every start (its module's name), if any.

    setuptools' editable install puts a ``.pth`` file in site-packages that imports a finder module,
    which imports ``pathlib``, ``re``, ``enum``, ``urllib.parse`` and ``importlib.util``: ~11 ms of
    every start, ``python -c "import numpy"`` included (which needs none of them), while a convert
    needs them anyway. The ratios of a development venv are therefore ~0.3x lower than those of a
    ``pip install .`` (measured 2026-12-24: ``python -c pass`` 22.1 ms editable, 10.5 ms installed).
    """
    return next((m for m in sys.modules if m.startswith("__editable__")), None)


def motion_block(path: Path) -> bytes:
    """The text after the ``Frame Time:`` line."""
    data = path.read_bytes()
    at = data.lower().index(b"frame time")
    return data[data.index(b"\n", at) + 1:]


def loadtxt(block: bytes) -> np.ndarray:
    return np.loadtxt(io.BytesIO(block), comments=None, ndmin=2)


def starts(rows: list[str], folder: Path, repeats: int) -> dict[str, float]:
    """Best seconds of ``python -c pass``, ``import numpy`` and the ``help``/``convert`` rows asked for.

    One round runs each once, in turn, so a slow spell of the shared host slows all of them
    rather than only the side measured during it (the ratios divide one by another).
    """
    cmds = {"pass": BARE_START, "numpy": IMPORT_NUMPY, "help": cli("--help"),
            "convert": cli("convert", str(CLIP), str(folder / "out.glb"))}
    wanted = [r for r in cmds if r in ("pass", "numpy") or r in rows]
    times = {r: float("inf") for r in wanted}
    for _ in range(repeats):
        for r in wanted:
            start = time.perf_counter()
            run(cmds[r], folder)
            times[r] = min(times[r], time.perf_counter() - start)
    return times


#: Write a dense FRAMES-frame BVH on the 31-joint skeleton (in a child: the parent stays small); prints J.
_GENERATE = """
import sys
import mocapcompress as mc
from mocapcompress.testing import make_clip, make_skeleton
sk = make_skeleton(chain=6, branches=5)
mc.write(sys.argv[1], make_clip(frames=int(sys.argv[2]), fps=120.0, skeleton=sk), dense=True)
print(sk.num_joints)
"""

#: ``np.loadtxt`` of a BVH's motion block in a fresh process, timed inside it (the file read excluded).
_LOADTXT = """
import io, sys, time
import numpy as np
data = open(sys.argv[1], "rb").read()
at = data.lower().index(b"frame time")
block = io.BytesIO(data[data.index(b"\\n", at) + 1:])
del data
start = time.perf_counter()
np.loadtxt(block, comments=None, ndmin=2)
print(time.perf_counter() - start)
"""

#: The console script's ``main`` with the conversion's read, compression and write timed; the seconds
#: of each go to the JSON file argv[1] (wrapping three calls costs nothing measurable), and the page
#: faults each took (``ru_minflt``: a fresh 4 KiB page, or a 2 MiB one where NumPy asked for huge pages)
#: under the stage's name with `` faults``.
_TIMED_CLI = """
import json, resource, sys, time
from mocapcompress import conversion
from mocapcompress.cli import main
spent = {}
def timed(name, fn):
    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        try:
            return fn(*args, **kwargs)
        finally:
            spent[name] = spent.get(name, 0.0) + time.perf_counter() - start
            spent[name + " faults"] = (spent.get(name + " faults", 0)
                                       + resource.getrusage(resource.RUSAGE_SELF).ru_minflt - faults)
    return wrapper
conversion._read_with = timed("read", conversion._read_with)
conversion.compress = timed("compress", conversion.compress)
conversion._write = timed("write", conversion._write)
out = sys.argv[1]
sys.argv = ["mocapcompress", *sys.argv[2:]]
code = main()
with open(out, "w") as fh:
    json.dump(spent, fh)
sys.exit(code)
"""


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
    ap.add_argument("--large-repeats", type=int, help="conversions of the large file (default: --repeats)")
    ap.add_argument("--blender-repeats", type=int, default=2, help="runs of each side of the blender row")
    args = ap.parse_args(argv)
    rows = args.rows.split(",")
    n = args.repeats
    if args.baseline is not None:
        compare(args.baseline.resolve(), [r for r in rows if r in ("help", "convert", "read", "compress")], n)
        return
    ratios: dict[str, tuple[float, str]] = {}
    notes: list[str] = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        if "large" in rows:  # first, while this process is small (see the module docstring)
            ratios.update(large(folder, args.frames, args.large_repeats or n, notes))
        if "help" in rows or "convert" in rows:
            t = starts(rows, folder, n)
            t_numpy = t["numpy"]
            hook = editable_finder()
            notes.append(f"`python -c pass`: {1e3 * t['pass']:.1f} ms"
                         + (f"; this venv's editable install runs {hook} at every start, the `import numpy` "
                            "baseline included (see `editable_finder`): expect lower ratios than installed"
                            if hook else " (no editable-install finder: as installed)"))
            for row in ("help", "convert"):
                if row in t:
                    ratios[row] = (t[row] / t_numpy, f"{t[row]:.3f} s / {t_numpy:.3f} s")
        if "read" in rows:
            import mocapcompress as mc

            path, _ = generated(folder, 10_000)
            block = motion_block(path)
            mc.read(path)  # warm: imports, plugin loading, the page cache
            t_read = best(lambda: mc.read(path), n)
            t_lt = best(lambda: loadtxt(block), n)
            ratios["read"] = (t_read / t_lt, f"{1e3 * t_read:.1f} ms / {1e3 * t_lt:.1f} ms")
        if "blender" in rows:
            ratios.update(blender(folder, args.blender_repeats, notes))
    order = [r for r in ("help", "convert", "read", "large", "memory", "blender") if r in ratios]
    ratios = {r: ratios[r] for r in order}
    load = os.getloadavg()
    large_n = f" ({args.large_repeats or n} of the large file)" if "large" in rows else ""
    print(f"best of {n}{large_n}; Python {sys.version.split()[0]}, NumPy {np.__version__}; {os.cpu_count()} cores; "
          f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} at the end\n")
    print("| row | ratio | target | meets | measured |")
    print("|-----|------:|-------:|:-----:|----------|")
    for key, (ratio, detail) in ratios.items():
        what, target = TARGETS[key]
        at_least = key in AT_LEAST
        meets = ratio >= target if at_least else ratio <= target
        print(f"| {what.format(frames=args.frames)} | {ratio:.2f}x | {'>=' if at_least else '<='} {target:g}x | "
              f"{'yes' if meets else 'no'} | {detail} |")
    for note in notes:
        print(f"\n{note}")


def blender(folder: Path, repeats: int, notes: list[str]) -> dict[str, tuple[float, str]]:
    """The ``blender`` row: Blender's import + decimate + export of :data:`BLENDER_CLIP` against our
    convert of it, whole processes, alternating, best of ``repeats`` each (see the module docstring)."""
    exe, xvfb = shutil.which("blender"), shutil.which("xvfb-run")
    if exe is None or xvfb is None:
        notes.append("blender row: not run, `blender` or `xvfb-run` not found (apt-get install blender xvfb "
                     "python3-numpy)")
        return {}
    script = ROOT / "benchmarks" / "blender_pipeline.py"
    theirs = [xvfb, "-a", exe, "--factory-startup", "--python", str(script), "--",
              str(BLENDER_CLIP), str(folder / "blender.glb"), "0.04"]
    ours = cli("convert", str(BLENDER_CLIP), str(folder / "ours.glb"))
    t_theirs = t_ours = float("inf")
    steps = ""
    for _ in range(repeats):
        start = time.perf_counter()
        done = subprocess.run(theirs, cwd=folder, capture_output=True, text=True, timeout=900)
        elapsed = time.perf_counter() - start
        result = next((line for line in done.stdout.splitlines() if line.startswith("RESULT")), None)
        if result is None:
            raise RuntimeError(f"blender failed ({done.returncode}): {done.stdout[-2000:]}{done.stderr[-2000:]}")
        if elapsed < t_theirs:
            t_theirs, steps = elapsed, result
        start = time.perf_counter()
        run(ours, folder)
        t_ours = min(t_ours, time.perf_counter() - start)
    version = subprocess.run([exe, "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    f = steps.split()
    notes.append(f"blender row: {version}; its fastest run: import {f[2]} s, decimate {f[4]} s, export {f[6]} s "
                 f"inside the script, {int(f[8]):,} -> {int(f[9]):,} F-curve keys; the rest of its {t_theirs:.1f} s "
                 "is Blender's start, add-ons and exit")
    return {"blender": (t_theirs / t_ours, f"{t_theirs:.2f} s / {t_ours:.3f} s")}


def split_text(split: dict[str, float]) -> str:
    """``read 1.00 s (12,345 faults), compress ...`` from a conversion's split (see :data:`_TIMED_CLI`)."""
    return ", ".join(f"{k} {v:.2f} s" + (f" ({split[k + ' faults']:,.0f} faults)" if k + " faults" in split else "")
                     for k, v in split.items() if not k.endswith(" faults"))


def large(folder: Path, frames: int, repeats: int, notes: list[str]) -> dict[str, tuple[float, str]]:
    """The ``large`` and ``memory`` rows: ``repeats`` conversions of a generated ``frames``-frame BVH.

    Each conversion is followed by an ``np.loadtxt`` of the file's motion block, both in fresh
    children of this (small) process, so load changes hit both sides. Appends the conversion's
    read / compress / write split and this process's own peak RSS to ``notes``.
    """
    path = folder / f"generated_{frames}.bvh"
    joints = int(subprocess.run([sys.executable, "-c", _GENERATE, str(path), str(frames)], cwd=folder,
                                check=True, capture_output=True, text=True).stdout)
    parent = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # what a child's ru_maxrss starts at
    out, split_file = folder / "big.glb", folder / "split.json"
    runs: list[tuple[float, int, dict[str, float]]] = []
    t_lt = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        rss = run([sys.executable, "-c", _TIMED_CLI, str(split_file), "-q", "convert", str(path), str(out)], folder)
        runs.append((time.perf_counter() - start, rss, json.loads(split_file.read_text())))
        t_one = float(subprocess.run([sys.executable, "-c", _LOADTXT, str(path)], cwd=folder, check=True,
                                     capture_output=True, text=True).stdout)
        t_lt = min(t_lt, t_one)
        # each pair as it comes, so a run cut short (one conversion can take minutes) still tells something
        print(f"large run {len(runs)}: convert {runs[-1][0]:.2f} s, peak RSS {rss / 2**20:.0f} MiB, "
              f"{split_text(runs[-1][2])}; np.loadtxt {t_one:.2f} s", file=sys.stderr, flush=True)
    t_big, _, split = min(runs, key=lambda r: r[0])
    peak = min(r for _, r, _ in runs)
    arrays = frames * joints * (4 + 3) * 8
    notes.append(f"{frames:,}-frame conversion, fastest of {repeats} ({path.stat().st_size / 2**20:.0f} MiB file, "
                 f"{joints} joints in the clip): " + split_text(split)
                 + "; every run: " + ", ".join(f"{t:.1f} s / {r / 2**20:.0f} MiB" for t, r, _ in runs)
                 + f"; this process's peak RSS when it spawned them: {parent / 2**20:.0f} MiB")
    return {"large": (t_big / t_lt, f"{t_big:.2f} s / {t_lt:.2f} s"),
            "memory": (peak / arrays, f"{peak / 2**20:.0f} MiB / {arrays / 2**20:.0f} MiB")}


def compare(baseline: Path, rows: list[str], n: int) -> None:
    """The rows on ``baseline`` and on this checkout, interleaved run by run, best of ``n`` each."""
    here = ROOT
    trees = {"baseline": baseline, "now": here}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)  # outside the checkout: the current folder would come first on sys.path
        cmds = {"pass": BARE_START, "numpy": IMPORT_NUMPY, "help": cli("--help"),
                "convert": cli("convert", str(CLIP), str(folder / "out.glb"))}
        wanted = ["pass", "numpy"] + [r for r in rows if r in ("help", "convert")]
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
    hook = editable_finder()
    print(f"best of {n}, runs interleaved; baseline {baseline}; load average {load[0]:.2f} {load[1]:.2f} "
          f"{load[2]:.2f} at the end; " + (f"editable install ({hook} runs at every start)\n" if hook else
                                          "no editable-install finder (as installed)\n"))
    print("| row | baseline | now | now / baseline |")
    print("|-----|---------:|----:|---------------:|")
    for r in wanted:
        b, a = times[(r, "baseline")], times[(r, "now")]
        what = {"numpy": "`python -c \"import numpy\"`", "pass": "`python -c pass`"}.get(r) or TARGETS[r][0]
        extra = "" if r in ("numpy", "pass") else (f" ({b / times[('numpy', 'baseline')]:.2f}x and "
                                         f"{a / times[('numpy', 'now')]:.2f}x `import numpy`)")
        print(f"| {what} | {b:.3f} s | {a:.3f} s | {a / b:.2f}{extra} |")
    for r, i, what in (("read", 0, f"warm `mc.read` of {CLIP.name}"), ("compress", 1, f"warm `compress()` of "
                                                                                         f"{CLIP.name}, defaults")):
        if r in rows:
            b, a = got["baseline"][i], got["now"][i]
            print(f"| {what} | {1e3 * b:.0f} ms | {1e3 * a:.0f} ms | {a / b:.2f} |")


if __name__ == "__main__":
    main()
