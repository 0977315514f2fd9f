"""``mocapcompress info FILE``: frames, fps, duration, unit, the skeleton tree and its channel layout."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

from mocapcompress.cli.common import add_format_options, add_input_arguments, global_flags, reader_options, tell_read

if TYPE_CHECKING:
    from mocapcompress.model import Clip, KeyframedClip

__all__ = ["add_parser", "run"]

#: What ``mocapcompress --help`` says of this subcommand (also without building its parser).
HELP = "describe a motion file"


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``info`` on an ``argparse`` subparsers object and return its parser."""
    p = subparsers.add_parser("info", parents=[global_flags()], help=HELP,
                              description="Describe a motion file: frames, fps, keys, unit and the skeleton.")
    p.add_argument("input", type=Path, metavar="FILE")
    add_input_arguments(p)
    add_format_options(p, "it goes to the reader")
    return p


def _tree_lines(clip: Clip | KeyframedClip) -> list[str]:
    sk = clip.skeleton
    depth = sk.depths()
    layouts = {k: v for k, v in clip.metadata.items() if k.endswith(":channels") and len(v) == sk.num_joints}
    lines = []
    for j, name in enumerate(sk.names):
        label = "End Site" if sk.is_end[j] else name
        note = ""
        for layout in layouts.values():
            if layout[j]:
                note = "  [" + " ".join(layout[j]) + "]"
        lines.append("  " * (depth[j] + 1) + label + note)
    return lines


def _source(meta: dict[str, Any], key: str) -> str:
    """``"guess: <how>"``, ``"user: <how>"``, ``"file"``...: where ``meta[key]`` came from, and how when known."""
    source = str(meta.get(f"{key}:source") or ("file" if key in meta else "not stored, the default"))
    how = meta.get(f"{key}:how")
    return f"{source}: {how}" if how else source


def _animations(args: argparse.Namespace) -> list[str]:
    """The animation names the input's reader lists ([] for a reader that lists none)."""
    from mocapcompress.host.registry import get_registry

    reader = get_registry().reader_for(args.input, args.from_format).item
    if reader.animations is None:
        return []
    options = {k: v for k, v in reader_options(args).items() if k != "animation" and k in reader.options}
    return list(reader.animations(args.input, **options))


def run(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    """Run a parsed ``info`` command; the description goes to ``out``."""
    from mocapcompress import conversion
    from mocapcompress.model import KeyframedClip
    from mocapcompress.orientation import up_axis_of
    from mocapcompress.units import known_unit

    start = time.perf_counter()
    clip = conversion.read(args.input, args.from_format, **reader_options(args))
    tell_read(args, err, args.input, time.perf_counter() - start)
    frames = clip.num_frames
    duration = (frames - 1) / clip.fps
    joints = int((~clip.skeleton.is_end).sum())
    ends = clip.skeleton.num_joints - joints
    print(f"file      {args.input}", file=out)
    names = _animations(args)
    if len(names) > 1:  # the lines below describe the one read: the first, or the one -o animation= chose
        chosen = clip.metadata.get("animation", names[0])
        listed = ", ".join(repr(n) for n in names)
        print(f"animation {chosen!r} of {len(names)}: {listed} (choose with -o animation=NAME)", file=out)
    print(f"frames    {frames} at {clip.fps:.6g} fps ({duration:.3f} s)", file=out)
    if isinstance(clip, KeyframedClip):
        print(f"keys      {clip.num_keys} ({100 * clip.num_keys / frames:.2f}% of frames)", file=out)
    print(f"joints    {joints} joints, {ends} end sites", file=out)
    meta = clip.metadata
    unit = known_unit(clip)  # always set: read() settles the unit (file, user or guess)
    if unit is not None:
        print(f"unit      {unit:g} m per unit ({_source(meta, 'unit')})", file=out)
    print(f"up axis   {up_axis_of(clip)} ({_source(meta, 'up_axis')})", file=out)
    print("skeleton", file=out)
    for line in _tree_lines(clip):
        print(line, file=out)
    return 0

