"""Rate-distortion of our .glb files against gltfpack's animation resampling, at equal bytes.

For every 120 fps CMU clip (``cmu_clips()``; 16_01_30fps.bvh is the one
30 fps clip of the set and is kept, marked) this writes

- our every-frame .glb (``method="none"``, and ``quantize=false
  channel_tolerance=0`` where the writer has them, so it is lossless up to
  float32: the writer's defaults would quantise rotations and drop per-channel
  keys before gltfpack sees them), the input of gltfpack and a check of the
  sampler (its error must be float32 noise);
- **gltfpack's curve**: that file through gltfpack 1.3 with ``-kn -af N`` for
  N in 5, 10, 15, 30 Hz, each without and with ``-cc`` (meshopt compression,
  higher ratio). ``-kn`` keeps the joint names so an engine can bind the
  animation; everything else is gltfpack's default, which is what a game
  developer shrinking an animation gets: rotations quantised to 12 bits
  (``-ar 12``), translations and scales to 16 (``-at``/``-as``), constant
  tracks dropped (no ``-ac``: a track equal to the node's own TRS changes
  nothing), the mesh quantised (``KHR_mesh_quantization``). ``-af 2`` and
  ``-af 60`` are added to the curve only to widen it: they add segments
  beyond its 5 and 30 Hz ends and change no interpolated value inside.
- **ours**: the default conversion, and (where the writer has the option)
  ``-o quantize=false``, ``-o mesh_quantization=true`` (the figure quantised as gltfpack's is,
  a required extension), ``-o meshopt=true`` (which quantises the figure too), plus the compressor options
  ``interpolation=cubic`` and ``fit=true``. Every file is written as
  ``mocapcompress convert`` writes it (:func:`mocapcompress.convert`), mesh and
  asset extras included, as is gltfpack's (it keeps the mesh, quantised).

Errors come from an independent sampler, three.js in Node
(``tests/js/rd_sample.mjs``: GLTFLoader + MeshoptDecoder + AnimationMixer,
one Node process per clip for all its files): the world position of every
joint of our skeleton, end sites included (they are named skin joints in the
.glb), looked up by node name, at every original frame ``mixer.setTime(f /
fps)``, against the original clip's forward kinematics (metres through the
writer's ``metres_per_unit``). A joint missing from a file would be placed by
its nearest present ancestor and the static chain below it (from the
every-frame file); the table says how many joints needed that (gltfpack
with ``-kn`` keeps them all). Errors are cm on a 170 cm body (error / body
height x 170, body height = :func:`mocapcompress.kinematics.body_height`):
the mean over frames and joints, the worst frame (largest per-frame mean)
and the max; also the max after the first 0.5 s, because many CMU clips
start with a T-pose frame, a step that resampling smears over the first
1 / rate seconds (our compressor keys steps on both sides).

At equal bytes: for each of our files, gltfpack's error at the same size,
interpolated linearly in log-bytes on its curve (without ``-c`` for ours,
with ``-cc`` for ``meshopt=true``); the ratio ``ours / gltfpack`` for the
mean and the max error. A size outside the curve is reported, not
extrapolated, with one exception for the mean: a file smaller than the
curve's smallest file, on a curve whose mean error falls at every step up in
bytes, gets ``ours / mean of gltfpack's smallest file`` as an upper bound of
its mean ratio (marked ``<=``), on the assumption that fewer bytes would not
lower gltfpack's error, as they do not at any step of its measured curve.
The meshopt files of the 57-joint DAZ clips are such files.

    python benchmarks/bench_rate_distortion.py [--clips N] [--only A.bvh,B.bvh] [--head] [--results]
                                               [--json out.json]

``--clips N`` runs the first N clips (default all 27), ``--only`` the named ones; ``--head`` measures
the committed HEAD (a ``git archive`` put first on PYTHONPATH) instead of the
working tree, which other engineers may be half-way through editing;
``--results`` writes the tables into benchmarks/RESULTS.md (this script's
section, replaced in place on a re-run).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import shutil
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from _common import (  # benchmarks/_common.py: scripts run from this folder
    BODY_CM,
    EVERY_OPTIONS,
    GLTFPACK,
    ROOT,
    cmu_clips,
    gltfpack,
    head_commit,
    metres_per_unit,
    put_section,
)
from numpy.typing import NDArray

import mocapcompress as mc
from mocapcompress.host.registry import get_registry

JS = ROOT / "tests" / "js"
SAMPLER = JS / "rd_sample.mjs"
RESULTS = ROOT / "benchmarks" / "RESULTS.md"
SECTION = "## Rate-distortion against gltfpack (`benchmarks/bench_rate_distortion.py`)"

#: gltfpack's resampling rates (Hz); 2 and 60 only extend the 5-30 Hz curve at its ends.
RATES = (2, 5, 10, 15, 30, 60)
#: The second max leaves out the start: a T-pose first frame is a step resampling smears over 1 / rate seconds.
SKIP_S = 0.5


@dataclass(frozen=True)
class Ours:
    """One of our variants: writer options, compressor options, and the gltfpack curve it is held against."""

    label: str
    write: dict[str, Any] = field(default_factory=dict)
    compress: dict[str, Any] = field(default_factory=dict)
    against: str = "gltfpack"  # "gltfpack" (no -c) or "gltfpack -cc"


OURS = (
    Ours("default"),
    Ours("quantize=false", write={"quantize": False}),
    Ours("mesh_quantization=true", write={"mesh_quantization": True}),
    Ours("meshopt=true", write={"meshopt": True}, against="gltfpack -cc"),
    Ours("interpolation=cubic", compress={"interpolation": "cubic"}),
    Ours("fit=true", compress={"fit": True}),
)


@dataclass
class Row:
    """One file's size and errors (cm on a 170 cm body)."""

    label: str
    bytes: int | None = None
    json_bytes: int | None = None  # the JSON chunk, part of ``bytes``
    mean: float = float("nan")
    worst_frame: float = float("nan")
    max: float = float("nan")
    max2: float = float("nan")  # max after the first SKIP_S seconds (many CMU clips start with a T-pose frame)
    folded: int = 0  # joints placed through an ancestor (missing from the file)
    note: str = ""
    ratio_mean: float | None = None
    ratio_max: float | None = None
    ratio_max2: float | None = None
    mean_bound: bool = False  # ratio_mean is an upper bound: the file is smaller than the curve's smallest


def writer_options() -> set[str]:
    """Options the installed glTF writer declares (a variant needing another one is skipped)."""
    return set(get_registry().writer_for("x.glb").item.options)


def _json_length(path: Path) -> int:
    """Length of a .glb's JSON chunk."""
    with open(path, "rb") as fh:
        return int(struct.unpack("<I", fh.read(16)[12:16])[0])


def start_sampler(jobs: list[dict[str, Any]], folder: Path) -> subprocess.Popen[str]:
    """Start one Node process sampling every file of ``jobs`` (runs while the next clip is prepared)."""
    spec = folder / "jobs.json"
    spec.write_text(json.dumps(jobs))
    return subprocess.Popen(["node", str(SAMPLER), str(spec)], cwd=JS, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def errors_cm(positions: NDArray[np.float64], truth: NDArray[np.float64], height_m: float,
              fps: float) -> tuple[float, float, float, float]:
    """Mean, worst-frame mean, max, and max after ``SKIP_S`` of the world-position error, cm on a 170 cm body."""
    e = np.linalg.norm(positions - truth, axis=-1) * (BODY_CM / height_m)
    late = e[int(np.ceil(SKIP_S * fps)):]
    return float(e.mean()), float(e.mean(axis=1).max()), float(e.max()), float(late.max(initial=0.0))


def at_bytes(curve: list[Row], size: int, key: str) -> float | None:
    """The curve's ``key`` error at ``size`` bytes, linear in log-bytes; None outside the curve."""
    pts = sorted((r.bytes, getattr(r, key)) for r in curve if r.bytes)
    xs = np.log([p[0] for p in pts])
    x = np.log(size)
    if not xs[0] <= x <= xs[-1]:
        return None
    return float(np.interp(x, xs, [p[1] for p in pts]))


def below_curve(curve: list[Row], size: int) -> float | None:
    """For a file smaller than every point of ``curve``: the mean error of the curve's smallest file,
    which bounds the curve's mean error at ``size`` from below, so ours / it bounds the ratio from
    above. Only when the curve's mean error falls as its bytes grow at every step (then it cannot
    fall by spending fewer bytes); None otherwise, or when ``size`` is not below the curve."""
    pts = sorted((r.bytes, r.mean) for r in curve if r.bytes)
    if not pts or size >= pts[0][0]:
        return None
    means = [m for _, m in pts]
    if any(b > a for a, b in zip(means, means[1:], strict=False)):
        return None
    return float(pts[0][1])


@dataclass
class Prepared:
    """A clip's files, the reference positions and the running sampler."""

    clip: Path
    fps: float
    rows: list[Row]
    files: list[Path]
    truth: NDArray[np.float64]
    height_m: float
    proc: subprocess.Popen[str]
    folder: Path


def prepare(path: Path, folder: Path, have: set[str]) -> Prepared:
    """Write every variant of one clip and start its sampler."""
    folder.mkdir(parents=True, exist_ok=True)
    clip = mc.read(path)
    assert isinstance(clip, mc.Clip)
    every = folder / "every.glb"
    lossless = {k: v for k, v in EVERY_OPTIONS.items() if k in have}
    mc.convert(path, every, method="none", write_options=lossless)
    scale = metres_per_unit(every)
    truth = mc.kinematics.world_positions(clip) * scale
    height_m = mc.kinematics.body_height(clip) * scale

    rows, files = [Row("every frame (gltfpack input)")], [every]
    for cc in (False, True):
        for rate in RATES:
            out = folder / f"gltfpack_{rate}{'_cc' if cc else ''}.glb"
            gltfpack(every, out, rate, cc)
            rows.append(Row(f"gltfpack{' -cc' if cc else ''} -af {rate}"))
            files.append(out)
    for v in OURS:
        missing = sorted(set(v.write) - have)
        if missing:
            rows.append(Row(v.label, note=f"writer has no {', '.join(missing)} option yet"))
            continue
        out = folder / f"ours_{len(files)}.glb"
        mc.convert(path, out, write_options=v.write, **v.compress)
        rows.append(Row(v.label))
        files.append(out)
    names = list(clip.skeleton.names)
    jobs = [{"file": str(f), "names": names, "fps": clip.fps, "frames": clip.num_frames,
             "reference": str(every), "out": str(f) + ".f32"} for f in files]
    return Prepared(path, clip.fps, rows, files, truth, height_m, start_sampler(jobs, folder), folder)


def finish(p: Prepared) -> list[Row]:
    """Wait for the sampler and fill in sizes, errors and the equal-bytes ratios."""
    out, err = p.proc.communicate()
    if p.proc.returncode:
        raise RuntimeError(f"{p.clip.name}: rd_sample.mjs failed:\n{err}")
    reports = {r["file"]: r for r in map(json.loads, out.splitlines())}
    measured = iter(p.files)
    for row in p.rows:
        if row.note:
            continue
        f = next(measured)
        row.bytes = f.stat().st_size
        row.json_bytes = _json_length(f)
        pos = np.fromfile(str(f) + ".f32", np.float32).reshape(p.truth.shape).astype(np.float64)
        row.mean, row.worst_frame, row.max, row.max2 = errors_cm(pos, p.truth, p.height_m, p.fps)
        row.folded = len(reports[str(f)]["missing"])
    curves = {c: [r for r in p.rows if r.label.startswith(c + " -af")] for c in ("gltfpack", "gltfpack -cc")}
    for v in OURS:
        row = next(r for r in p.rows if r.label == v.label)
        if row.bytes is None:
            continue
        gm, gx, g2 = (at_bytes(curves[v.against], row.bytes, k) for k in ("mean", "max", "max2"))
        if gm is None or gx is None or g2 is None:
            bound = below_curve(curves[v.against], row.bytes)
            if bound is None:
                row.note = f"outside {v.against}'s curve"
            else:
                row.ratio_mean, row.mean_bound = row.mean / bound, True
                row.note = f"below {v.against}'s curve: mean ratio at most this"
            continue
        row.ratio_mean, row.ratio_max, row.ratio_max2 = row.mean / gm, row.max / gx, row.max2 / g2
        row.note = f"vs {v.against}"
    shutil.rmtree(p.folder, ignore_errors=True)
    return p.rows


def fmt(x: float | None, digits: int = 2) -> str:
    return "" if x is None or x != x else f"{x:.{digits}f}"


def clip_table(name: str, fps: float, rows: list[Row]) -> str:
    """Markdown table of one clip."""
    lines = [f"**{name}** ({fps:.0f} fps)", "",
             "| file | bytes | of which JSON | mean cm | worst frame cm | max cm | max cm after 0.5 s | ratio mean |"
             " ratio max | ratio max after 0.5 s | note |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        note = r.note + (f"; {r.folded} joints via an ancestor" if r.folded else "")
        lines.append(f"| {r.label} | {r.bytes or ''} | {r.json_bytes or ''} | {fmt(r.mean, 3)} | "
                     f"{fmt(r.worst_frame, 3)} | {fmt(r.max)} | "
                     f"{fmt(r.max2)} | {'<= ' if r.mean_bound else ''}{fmt(r.ratio_mean)} | {fmt(r.ratio_max)} | "
                     f"{fmt(r.ratio_max2)} | {note} |")
    return "\n".join(lines)


def summary_table(results: dict[str, list[Row]]) -> str:
    """Min/median/max of the ratios over clips per variant, and the targets."""
    lines = ["| variant | against | clips compared | mean ratio min / median / max | max ratio min / median / max |"
             " max after 0.5 s ratio min / median / max | bytes / every-frame bytes (mean) |",
             "|---|---|---:|---|---|---|---:|"]
    for v in OURS:
        rows = [next(r for r in rs if r.label == v.label) for rs in results.values()]
        got = [r for r in rows if r.ratio_mean is not None]
        if not any(r.bytes for r in rows):
            lines.append(f"| {v.label} | {v.against} | 0 | not in the writer yet | | | |")
            continue
        every = [rs[0].bytes for rs in results.values()]
        share = statistics.mean(r.bytes / e for r, e in zip(rows, every, strict=True) if r.bytes and e)

        def mmm(xs: list[float]) -> str:
            return f"{min(xs):.2f} / {statistics.median(xs):.2f} / {max(xs):.2f}" if xs else "-"

        bounded = sum(r.mean_bound for r in got)
        lines.append(f"| {v.label} | {v.against} | {len(got)} of {len(rows)}"
                     f"{f' ({bounded} bounded)' if bounded else ''} | "
                     f"{mmm([r.ratio_mean for r in got if r.ratio_mean is not None])} | "
                     f"{mmm([r.ratio_max for r in got if r.ratio_max is not None])} | "
                     f"{mmm([r.ratio_max2 for r in got if r.ratio_max2 is not None])} | {100 * share:.1f}% |")
    return "\n".join(lines)


def targets(results: dict[str, list[Row]]) -> list[str]:
    """Whether the issue's targets are met, on every clip."""
    out = []
    for label, mean_t, max_t in (("default", 0.5, 1.0), ("meshopt=true", 0.5, None),
                                 ("mesh_quantization=true", 0.5, 1.0)):
        rows = [r for rs in results.values() for r in rs if r.label == label]
        if not rows:
            continue
        if not any(r.bytes for r in rows):
            out.append(f"- `{label}`: not measured (writer option missing)")
            continue
        ok_mean = [r for r in rows if r.ratio_mean is not None and r.ratio_mean <= mean_t]
        bounded = sum(r.mean_bound for r in ok_mean)
        line = (f"- `{label}` mean <= {mean_t}x gltfpack at equal bytes: {len(ok_mean)} of {len(rows)} clips"
                + (f" ({bounded} of them smaller than gltfpack's smallest file, the ratio an upper bound)"
                   if bounded else ""))
        if max_t is not None:
            ok_max = [r for r in rows if r.ratio_max is not None and r.ratio_max <= max_t]
            line += f"; max no higher: {len(ok_max)} of {len(rows)} clips"
            met = len(ok_mean) == len(ok_max) == len(rows)
        else:
            met = len(ok_mean) == len(rows)
        if label == "mesh_quantization=true":  # for comparison: the default's target, with gltfpack's extension
            out.append(line + " (for comparison, not a target: KHR_mesh_quantization is a required extension)")
            continue
        out.append(line + (" -- **met**" if met else " -- **missed**"))
    pairs = [(next(r for r in rs if r.label == "default"), next(r for r in rs if r.label == "fit=true"))
             for rs in results.values()]
    pairs = [(d, f) for d, f in pairs if d.bytes and f.bytes]
    if pairs:
        def mmm(xs: list[float]) -> str:
            return f"{min(xs):.3f} / {statistics.median(xs):.3f} / {max(xs):.3f}"

        size = [(f.bytes or 0) / (d.bytes or 1) for d, f in pairs]
        out.append(f"- `fit=true` against `default` (min / median / max over {len(pairs)} clips): bytes x "
                   f"{mmm(size)}, mean error x {mmm([f.mean / d.mean for d, f in pairs])}, "
                   f"max error x {mmm([f.max / d.max for d, f in pairs])}")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clips", type=int, default=0, help="first N clips only (default: all)")
    ap.add_argument("--only", default="", help="comma-separated clip names (e.g. 02_01_daz.bvh,01_01.bvh)")
    ap.add_argument("--results", action="store_true", help="write the tables into benchmarks/RESULTS.md")
    ap.add_argument("--json", type=Path, help="also write every row as JSON")
    ap.add_argument("--head", action="store_true", help="measure the committed HEAD, not the working tree")
    args = ap.parse_args()
    if args.head and SNAPSHOT not in os.environ:
        sys.exit(_rerun_on_head())
    code = os.environ.get(SNAPSHOT) or f"working tree at {head_commit()}"
    print(f"mocapcompress from {Path(mc.__file__).parent} ({code})", flush=True)

    clips = cmu_clips()[: args.clips or None]
    if args.only:
        wanted = set(args.only.split(","))
        clips = [c for c in clips if c.name in wanted]
        if args.results or not clips:
            sys.exit("--only is for quick looks: it cannot be combined with --results and must name shared clips")
    have = writer_options()
    start = time.perf_counter()
    results: dict[str, list[Row]] = {}
    fps: dict[str, float] = {}
    tables = []
    with tempfile.TemporaryDirectory() as tmp:
        pending: Prepared | None = None
        for i, path in enumerate([*clips, None]):
            nxt = prepare(path, Path(tmp) / str(i), have) if path is not None else None
            if pending is not None:  # sample clip i-1 while clip i was written
                results[pending.clip.name] = finish(pending)
                fps[pending.clip.name] = pending.fps
                tables.append(clip_table(pending.clip.name, pending.fps, results[pending.clip.name]))
                print(tables[-1] + "\n", flush=True)
            pending = nxt
    seconds = time.perf_counter() - start
    summary = summary_table(results)
    goal = targets(results)
    print(summary + "\n\n" + "\n".join(goal))
    print(f"{len(results)} clips in {seconds:.0f} s")

    if args.json:
        args.json.write_text(json.dumps({k: [vars(r) for r in v] for k, v in results.items()}, indent=1))
    if args.results:
        load = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
        gp = subprocess.run([str(GLTFPACK), "-v"], capture_output=True, text=True).stdout.strip()
        flag = " --head" if SNAPSHOT in os.environ else ""
        head = (f"{SECTION}\n\n`python benchmarks/bench_rate_distortion.py{flag} --results` on "
                f"{datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC, "
                f"{code}, {gp}, {platform.machine()} with {os.cpu_count()} cores shared "
                f"(`uptime`: {load}); {len(results)} clips in {seconds:.0f} s.\n\n"
                "Errors: world joint positions sampled by three.js (tests/js/rd_sample.mjs) at every "
                "original frame against the original BVH, cm on a 170 cm body; ratios are ours / "
                "gltfpack at the same bytes (log-bytes interpolation on gltfpack's -af curve; no `-c` "
                "for ours, `-cc` for `meshopt=true`; a size outside the curve is not extrapolated, except that a "
                "file smaller than the curve's smallest, on a curve whose mean falls at every step, gets "
                "ours / that smallest file's mean as an upper bound, marked <=). "
                "gltfpack flags: `-kn -af N [-cc]`, defaults otherwise (12-bit rotations, constant tracks "
                "dropped); its input is our every-frame .glb written lossless (`--method none -o quantize=false "
                "-o channel_tolerance=0`). N = 5, 10, 15, 30 Hz as asked, plus 2 and 60 Hz to widen the curve "
                "at its ends. \"after 0.5 s\" leaves out the start, where the T-pose first frame of many CMU "
                "clips is a step that resampling smears. Variants the writer lacks are noted. See the "
                "script's docstring for the method.\n\n")
        text = head + summary + "\n\n" + "\n".join(goal) + "\n\nPer clip:\n\n" + "\n\n".join(tables) + "\n"
        put_section(RESULTS, SECTION, text)


SNAPSHOT = "MOCAP_RD_SNAPSHOT"  # set in the re-run on a HEAD snapshot: what is measured


def _rerun_on_head() -> int:
    """Run this script again with a ``git archive`` of HEAD first on PYTHONPATH; its exit code."""
    commit = head_commit()
    with tempfile.TemporaryDirectory() as snap:
        archive = subprocess.run(["git", "archive", "HEAD"], cwd=ROOT, capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", snap], input=archive, check=True)
        path = [snap, str(Path(snap) / "plugins"), os.environ.get("PYTHONPATH", "")]
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in path if p),
               SNAPSHOT: f"committed HEAD {commit} (git archive)"}
        argv = [a for a in sys.argv[1:] if a != "--head"]
        return subprocess.run([sys.executable, str(Path(__file__).resolve()), *argv], env=env).returncode


if __name__ == "__main__":
    main()
