"""How Blender plays our .glb files, against the specification's playback and the original clip.

For every 120 fps CMU clip (``cmu_clips()``, 16_01_30fps.bvh kept) this writes the glTF
variants a Blender user may be handed:

- ``default``: what ``mocapcompress convert`` writes (quantized rotations, per-channel keys);
- ``channel_tolerance=0``: every pose key in every channel (the pose keys' own playback);
- ``channel_tolerance=0.01``: per-channel keys thinned ten times harder than the default, so
  that keys of a channel lie far apart (at the default, most CMU clips thin few channels);
- ``interpolation=cubic``: CUBICSPLINE samplers with tangents;
- ``meshopt=true``: ``EXT_meshopt_compression``, a required extension;

and, beside them, the peer's: gltfpack 1.3 (npm, ``tests/js``) resampling our every-frame file
(written lossless, as ``bench_rate_distortion.py`` does) at 5 and 10 Hz with ``-kn`` and no ``-c``
(its core-glTF output, which Blender opens).

Each file is imported by Blender's own glTF importer (``io_scene_gltf2``, its defaults; the scene
at the clip's frame rate, so a key at ``t`` lands on frame ``t x fps``) in one Blender process per
clip (``benchmarks/blender_playback.py``), which writes the world position of every joint (its pose
bone's head) at every original frame. Against it:

- **the specification's playback**: this package's reader and ``KeyframedClip.sample()`` of the
  same file (slerp for LINEAR rotations, Hermite splines for CUBICSPLINE), which three.js matches
  within 1e-4 of body height (tests/test_gltf_node.py);
- **the original**: the BVH's forward kinematics in metres, as bench_rate_distortion.py measures.

Errors are cm on a 170 cm body (error / body height x 170), mean over frames and joints and max.
A file Blender cannot import is reported with Blender's message.

    python benchmarks/bench_blender_playback.py [--only A.bvh,B.bvh] [--results]

Needs ``blender`` on PATH (Debian: ``apt-get install blender``; measured with 3.4.1); no display.
``--results`` writes the tables into benchmarks/RESULTS.md (this script's section, replaced in place).
"""

from __future__ import annotations

import argparse
import datetime
import json
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from _common import (  # benchmarks/_common.py
    BODY_CM,
    EVERY_OPTIONS,
    ROOT,
    cmu_clips,
    glb_json,
    gltfpack,
    head_commit,
    metres_per_unit,
    put_section,
)
from numpy.typing import NDArray

import mocapcompress as mc
from mocapcompress import kinematics

RESULTS = ROOT / "benchmarks" / "RESULTS.md"
SECTION = "## Blender's playback of our glTF files (`benchmarks/bench_blender_playback.py`)"
SCRIPT = ROOT / "benchmarks" / "blender_playback.py"

#: label -> (writer options, compressor options)
VARIANTS: dict[str, tuple[dict[str, Any], dict[str, Any]]] = {
    "default": ({}, {}),
    "channel_tolerance=0": ({"channel_tolerance": 0.0}, {}),
    "channel_tolerance=0.01": ({"channel_tolerance": 0.01}, {}),
    "interpolation=cubic": ({}, {"interpolation": "cubic"}),
    "meshopt=true": ({"meshopt": True}, {}),
}
#: label -> gltfpack's resampling rate (Hz), on our every-frame file
PEER: dict[str, int] = {"gltfpack -af 5": 5, "gltfpack -af 10": 10}


def _track_keys(path: Path) -> int:
    """Keys over all channels of the file's animation (each sampler's input count)."""
    doc = glb_json(path)
    return sum(doc["accessors"][s["input"]]["count"] for a in doc["animations"] for s in a["samplers"])


def _cm(e: NDArray[np.float64], height: float) -> NDArray[np.float64]:
    return e / height * BODY_CM


def measure_clip(src: Path, folder: Path, blender: str) -> dict[str, dict[str, Any]]:
    """Every variant of ``src`` written, played by Blender and compared; label -> row."""
    clip = mc.read(src)
    assert isinstance(clip, mc.Clip)
    names = list(clip.skeleton.names)
    files: dict[str, Path] = {}
    jobs = []
    for label, (write, compress) in VARIANTS.items():
        out = folder / f"{src.stem}_{len(files)}.glb"
        mc.convert(src, out, write_options=write, **compress)
        files[label] = out
    every = folder / f"{src.stem}_every.glb"
    mc.convert(src, every, method="none", write_options=EVERY_OPTIONS)
    for label, rate in PEER.items():
        out = folder / f"{src.stem}_{len(files)}.glb"
        gltfpack(every, out, rate, cc=False)
        files[label] = out
    for out in files.values():
        jobs.append({"file": str(out), "names": names, "fps": clip.fps, "frames": clip.num_frames,
                     "out": str(out) + ".f32"})
    (folder / "jobs.json").write_text(json.dumps(jobs))
    done = subprocess.run([blender, "-b", "--factory-startup", "--python", str(SCRIPT), "--",
                           str(folder / "jobs.json")], capture_output=True, text=True, timeout=1800, check=False)
    reports = {r["file"]: r for r in (json.loads(line[7:]) for line in done.stdout.splitlines()
                                      if line.startswith("RESULT "))}
    if len(reports) != len(jobs):
        raise RuntimeError(f"{src.name}: blender_playback.py failed ({done.returncode}):\n{done.stdout[-3000:]}"
                           f"{done.stderr[-3000:]}")
    scale = metres_per_unit(files["default"])
    truth = kinematics.world_positions(clip) * scale
    height = kinematics.body_height(clip) * scale
    rows: dict[str, dict[str, Any]] = {}
    for label, path in files.items():
        rep = reports[str(path)]
        row: dict[str, Any] = {"bytes": path.stat().st_size, "track_keys": _track_keys(path)}
        back = mc.read(path)  # a cubic file reads back dense (the reader evaluates its splines)
        dense = back.sample() if isinstance(back, mc.KeyframedClip) else back
        order = [list(dense.skeleton.names).index(n) for n in names]
        # gltfpack's last key may lie before or past the clip's last frame: the frames the original has,
        # the last pose held after the last key (as players hold it)
        spec = kinematics.world_positions(dense)[: clip.num_frames, order]
        spec = np.concatenate([spec, np.repeat(spec[-1:], clip.num_frames - len(spec), axis=0)])
        row["spec_vs_original"] = float(_cm(np.linalg.norm(spec - truth, axis=-1), height).mean())
        if "error" in rep:
            row["error"] = rep["error"]
        else:
            got = np.fromfile(str(path) + ".f32", np.float32).reshape(truth.shape).astype(np.float64)
            off = _cm(np.linalg.norm(got - spec, axis=-1), height)
            row.update(missing=len(rep["missing"]), off_mean=float(np.nanmean(off)), off_max=float(np.nanmax(off)),
                       blender_vs_original=float(np.nanmean(_cm(np.linalg.norm(got - truth, axis=-1), height))))
        rows[label] = row
    return rows


def _f(x: float | None, digits: int = 3) -> str:
    return "" if x is None else f"{x:.{digits}f}"


def clip_table(name: str, rows: dict[str, dict[str, Any]]) -> str:
    lines = [f"**{name}**", "",
             "| file | bytes | keys over all channels | Blender off the specification: mean cm | max cm "
             "| mean error vs original: Blender | specification (three.js) | note |",
             "|---|---:|---:|---:|---:|---:|---:|---|"]
    for label, r in rows.items():
        note = f"Blender: {r['error']}" if "error" in r else (f"{r['missing']} joints missing" if r["missing"] else "")
        lines.append(f"| {label} | {r['bytes']} | {r['track_keys']} | {_f(r.get('off_mean'))} | "
                     f"{_f(r.get('off_max'), 2)} | "
                     f"{_f(r.get('blender_vs_original'))} | {_f(r['spec_vs_original'])} | {note} |")
    return "\n".join(lines)


def summary(results: dict[str, dict[str, dict[str, Any]]]) -> str:
    lines = ["| file | imported | keys over all channels / every-key file's (median) | Blender off the "
             "specification, mean cm: min / median / max | max cm: median / max "
             "| Blender / specification mean error vs original: min / median / max |",
             "|---|---:|---:|---|---|---|"]
    for label in [*VARIANTS, *PEER]:
        rows = [r[label] for r in results.values()]
        ok = [r for r in rows if "error" not in r]
        if not ok:
            errors = sorted({r["error"] for r in rows})
            lines.append(f"| {label} | 0 of {len(rows)} | | Blender: {'; '.join(errors)} | | |")
            continue
        share = statistics.median(r[label]["track_keys"] / r["channel_tolerance=0"]["track_keys"]
                                  for r in results.values())
        means = [r["off_mean"] for r in ok]
        maxes = [r["off_max"] for r in ok]
        ratio = [r["blender_vs_original"] / r["spec_vs_original"] for r in ok]
        lines.append(f"| {label} | {len(ok)} of {len(rows)} | {share:.2f} | {min(means):.3f} / "
                     f"{statistics.median(means):.3f} / "
                     f"{max(means):.3f} | {statistics.median(maxes):.2f} / {max(maxes):.2f} | "
                     f"{min(ratio):.2f} / {statistics.median(ratio):.2f} / {max(ratio):.2f} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default="", help="comma-separated clip names (e.g. 01_01.bvh,05_06.bvh)")
    ap.add_argument("--results", action="store_true", help="write the tables into benchmarks/RESULTS.md")
    args = ap.parse_args()
    blender = shutil.which("blender")
    if blender is None:
        sys.exit("blender is not on PATH (Debian: apt-get install blender)")
    version = subprocess.run([blender, "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    clips = cmu_clips()
    if args.only:
        wanted = set(args.only.split(","))
        clips = [c for c in clips if c.name in wanted]
        if args.results or not clips:
            sys.exit("--only is for quick looks: it cannot be combined with --results and must name shared clips")
    start = time.perf_counter()
    results: dict[str, dict[str, dict[str, Any]]] = {}
    tables = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, src in enumerate(clips):
            folder = Path(tmp) / str(i)
            folder.mkdir()
            results[src.name] = measure_clip(src, folder, blender)
            tables.append(clip_table(src.name, results[src.name]))
            print(tables[-1] + "\n", flush=True)
    seconds = time.perf_counter() - start
    text = summary(results)
    print(text + f"\n\n{len(results)} clips in {seconds:.0f} s ({version})")
    if args.results:
        commit = head_commit()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                               capture_output=True, text=True).stdout.strip()
        head = (f"{SECTION}\n\n`python benchmarks/bench_blender_playback.py --results` on "
                f"{datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC, {commit}"
                f"{' with uncommitted changes' if dirty else ''}, {version}, {platform.machine()}; "
                f"{len(results)} clips in {seconds:.0f} s.\n\n"
                "Blender's glTF importer with its defaults, the scene at the clip's rate; world joint positions "
                "(pose bone heads) at every original frame. \"Off the specification\" is Blender against "
                "this package's `sample()` of the same file (three.js plays it within 1e-4 of body height); "
                "errors against the original are the BVH's forward kinematics. cm on a 170 cm body. See the "
                "script's docstring.\n\n")
        put_section(RESULTS, SECTION, head + text + "\n\nPer clip:\n\n" + "\n\n".join(tables) + "\n")


if __name__ == "__main__":
    main()
