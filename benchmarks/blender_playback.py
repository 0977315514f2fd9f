"""Blender's playback of glTF files, for ``bench_blender_playback.py``, run inside Blender.

    blender -b --factory-startup --python benchmarks/blender_playback.py -- JOBS.json

``JOBS.json`` is a list of ``{"file", "names", "fps", "frames", "out"}``. For each job this starts
from an empty scene at the job's frame rate, imports the file with Blender's glTF importer (its
defaults), and writes to ``out`` the world position of every named joint (the head of the pose bone
the importer made for that node) at every original frame, as float32 ``(frames, joints, 3)`` in
glTF's axes (Blender's importer turns +Y up into +Z up; this turns it back). It prints one ``RESULT``
JSON line per job: the frame the first key landed on, the bones missing and, when the import failed,
Blender's error.
"""

import json
import sys
import traceback

import bpy
import numpy as np


def _armature() -> "bpy.types.Object | None":
    return next((o for o in bpy.context.scene.objects if o.type == "ARMATURE"), None)


def play(job: dict) -> dict:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    fps = float(job["fps"])
    rate = max(1, round(fps))  # Blender's importer keys at t x scene.render.fps, an integer
    scene.render.fps, scene.render.fps_base = rate, 1.0
    try:
        bpy.ops.import_scene.gltf(filepath=job["file"])
    except Exception as exc:  # the importer's own message (an unsupported required extension, ...)
        return {"file": job["file"], "error": str(exc).strip().splitlines()[-1]}
    arm = _armature()
    if arm is None or arm.animation_data is None or arm.animation_data.action is None:
        return {"file": job["file"], "error": "no animated armature after import"}
    start = float(arm.animation_data.action.frame_range[0])
    bones = arm.pose.bones
    names = job["names"]
    missing = [n for n in names if n not in bones]
    present = [(i, bones[n]) for i, n in enumerate(names) if n in bones]
    out = np.full((int(job["frames"]), len(names), 3), np.nan, np.float32)
    world = arm.matrix_world
    for f in range(int(job["frames"])):  # Blender evaluates one frame at a time; our files start at t = 0
        at = start + f * rate / fps  # original frame f is at t = f / fps
        whole = int(np.floor(at))
        scene.frame_set(whole, subframe=float(at - whole))
        for i, pb in present:
            p = world @ pb.head
            out[f, i] = (p.x, p.z, -p.y)  # Blender Z up -> glTF Y up
    out.tofile(job["out"])
    return {"file": job["file"], "start": start, "missing": missing}


def main(path: str) -> None:
    for job in json.load(open(path)):
        try:
            result = play(job)
        except Exception:
            result = {"file": job["file"], "error": traceback.format_exc().strip().splitlines()[-1]}
        print("RESULT " + json.dumps(result), flush=True)


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1])
