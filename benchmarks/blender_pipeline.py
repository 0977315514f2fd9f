"""Blender's own pipeline for the speed benchmark's ``blender`` row, run inside Blender.

    xvfb-run -a blender --factory-startup --python benchmarks/blender_pipeline.py -- IN.bvh OUT.glb KEEP

Imports the BVH with Blender's importer, decimates every F-curve of the armature's action with
the Graph Editor's Decimate (ratio mode, keeping the fraction KEEP of the keys, 0.04 for the
issue's 4%), exports a GLB with Blender's glTF exporter (its keys, not resampled), prints one
``RESULT`` line (seconds of each step, keys before and after) and quits. Decimate is a Graph
Editor operator, so Blender needs a window: a virtual screen from ``xvfb-run``. Debian's Blender
3.4 runs on Python 3.11, which refuses the BVH importer's ``open(path, 'rU')``: the importer's
``open`` is given the same call without ``U`` (no effect on the timing).
"""

import builtins
import sys
import time
import traceback

import bpy


def _importer_open() -> None:
    import io_anim_bvh.import_bvh as importer

    importer.open = lambda file, mode="r", *a, **k: builtins.open(file, mode.replace("U", ""), *a, **k)


def main(src: str, dst: str, keep: float) -> None:
    _importer_open()
    t0 = time.perf_counter()
    bpy.ops.import_anim.bvh(filepath=src, update_scene_fps=True, update_scene_duration=True)
    t1 = time.perf_counter()
    action = bpy.context.selected_objects[0].animation_data.action
    before = sum(len(fc.keyframe_points) for fc in action.fcurves)
    window = bpy.context.window_manager.windows[0]
    area = window.screen.areas[0]
    area.type = "GRAPH_EDITOR"
    space = area.spaces.active
    space.dopesheet.show_only_selected = False  # a bone's F-curves are hidden unless the bone is selected
    space.dopesheet.show_hidden = True
    for fc in action.fcurves:
        fc.select = True
        for point in fc.keyframe_points:
            point.select_control_point = True
    region = next(r for r in area.regions if r.type == "WINDOW")
    with bpy.context.temp_override(window=window, area=area, space_data=space, region=region):
        bpy.ops.graph.decimate(mode="RATIO", factor=1.0 - keep)  # factor: the share of keys removed
    t2 = time.perf_counter()
    after = sum(len(fc.keyframe_points) for fc in action.fcurves)
    # not "always sample": that would resample every frame and undo the decimation
    bpy.ops.export_scene.gltf(filepath=dst, export_format="GLB", export_animations=True, export_force_sampling=False)
    t3 = time.perf_counter()
    print(f"RESULT import {t1 - t0:.3f} decimate {t2 - t1:.3f} export {t3 - t2:.3f} keys {before} {after}",
          flush=True)


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1:]
    try:
        main(args[0], args[1], float(args[2]))
    except Exception:  # reported to the benchmark, which fails on a missing RESULT line
        traceback.print_exc()
    bpy.ops.wm.quit_blender()
