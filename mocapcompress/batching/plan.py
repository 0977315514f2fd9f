"""Planning a batch: which files are inputs, where their outputs go, which are already done.

Inputs are the files a reader claims by extension; ASF files are skeletons
(the AMC reader finds ``SUBJECT.asf`` beside ``SUBJECT_TRIAL.amc``), and
``.keys.json`` sidecars belong to their sparse BVH, so neither is a job.
Hidden files (``.name``) are never inputs: they are staging files, the
completion record and the lock.

The completion record ``OUT/.mocapcompress-batch.jsonl`` gets one JSON line
per finished job, appended and fsynced after the output was renamed into
place. A line cut short by a kill is ignored when read back. ``resume`` skips
a job only when its line names the same input and settings, the output still
has the size and modification time recorded then, the input is unchanged,
and the output is not older than the input.
"""

from __future__ import annotations

import glob
import hashlib
import json
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TextIO

from mocapcompress.atomic import is_partial_name, writer_alive
from mocapcompress.batching.jobs import BatchResult, Job
from mocapcompress.errors import MocapError, OptionError, UnknownFormatError
from mocapcompress.host.registry import get_registry

__all__ = ["plan_jobs", "writer_for_batch", "settings_key", "Manifest", "OutputLock", "sweep_partials", "MANIFEST_NAME"]

MANIFEST_NAME = ".mocapcompress-batch.jsonl"
LOCK_NAME = ".mocapcompress-batch.lock"
SKELETON_EXTENSIONS = (".asf",)
SIDECAR_SUFFIXES = (".keys.json",)
# OutputStage's temporary names of earlier versions: ".{stem}.{8 random chars}.part{suffix}", and the
# ".old" links a commit keeps of the files it replaces (left behind only if it was killed mid-commit).
# Current names (mocapcompress.atomic.temp_name) carry the writer's pid: swept only once it is gone.
_PARTIAL = re.compile(r"^\..+\.[a-z0-9_]{8}\.(part|old)(\.[^.]+)?$")
_MAGIC = re.compile(r"[*?\[]")


def _match_extension(name: str, extensions: Sequence[str]) -> str | None:
    """The longest of ``extensions`` that ``name`` ends with (case-insensitive)."""
    lower = name.lower()
    hits = [e for e in extensions if lower.endswith(e) and len(lower) > len(e)]
    return max(hits, key=len) if hits else None


def _is_input(path: Path, extensions: Sequence[str]) -> bool:
    name = path.name.lower()
    if name.startswith(".") or name.endswith(SIDECAR_SUFFIXES) or name.endswith(SKELETON_EXTENSIONS):
        return False
    return _match_extension(name, extensions) is not None


def _walk(folder: Path, extensions: Sequence[str]) -> list[Path]:
    found = []
    for dirpath, dirnames, filenames in os.walk(folder):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        found += [Path(dirpath, f) for f in sorted(filenames) if _is_input(Path(f), extensions)]
    return found


def _glob_root(pattern: str) -> Path:
    parts = Path(pattern).parts
    fixed = list(parts[: next(i for i, p in enumerate(parts) if _MAGIC.search(p))])
    return Path(*fixed) if fixed else Path(".")


def expand_sources(sources: Sequence[str | os.PathLike[str]], extensions: Sequence[str]) -> list[tuple[Path, Path]]:
    """``(file, root)`` for every input: files as given, folders walked, globs expanded.

    Raises
    ------
    MocapError
        For a source that names nothing (a typo should not pass as an empty batch).
    """
    pairs: list[tuple[Path, Path]] = []
    for source in sources:
        text = os.fspath(source)
        path = Path(text)
        if path.is_file():
            if not path.name.lower().endswith(SKELETON_EXTENSIONS):
                pairs.append((path, path.parent))
        elif path.is_dir():
            pairs += [(f, path) for f in _walk(path, extensions)]
        elif _MAGIC.search(text):
            root = _glob_root(text)
            matches = sorted(glob.glob(text, recursive=True))
            if not matches:
                raise MocapError(f"{text}: the pattern matches no file")
            for m in map(Path, matches):
                if m.is_dir():
                    pairs += [(f, root) for f in _walk(m, extensions)]
                elif _is_input(m, extensions):
                    pairs.append((m, root))
        else:
            raise MocapError(f"{text}: no such file or folder")
    return pairs


def writer_for_batch(to: str) -> tuple[str, str]:
    """(writer name, output extension) for ``--to``: a writer name or one of its extensions.

    A writer name gives the writer's first extension (``gltf`` -> ``.glb``), an
    extension gives itself (``gltf`` writer, ``.gltf``); resolution, and its
    errors, are :meth:`~mocapcompress.host.registry.Registry.writer_for`'s.
    """
    writer = get_registry().writer_for(None, to).item
    wanted = "." + to.strip().lstrip(".").lower()
    named = [] if to == writer.name else [e for e in writer.extensions if e.lower() == wanted]
    choices = named or list(writer.extensions)
    if not choices:
        raise UnknownFormatError(f"writer {writer.name!r} declares no extension, so a batch cannot name its outputs")
    return writer.name, choices[0]


def _split_read_options(path: Path, read_options: Mapping[str, Any]) -> dict[str, Any]:
    """The read options this file's reader declares (batches may mix formats)."""
    if not read_options:
        return {}
    declared = get_registry().reader_for(path).item.options
    return {k: v for k, v in read_options.items() if k in declared}


def plan_jobs(
    sources: Sequence[str | os.PathLike[str]],
    out: Path,
    to: str,
    *,
    method: str | None,
    read_options: Mapping[str, Any],
    write_options: Mapping[str, Any],
    compress_options: Mapping[str, Any],
    frames: tuple[int, int] | None = None,
    skip_rest_pose: bool = False,
) -> tuple[list[Job], list[BatchResult]]:
    """The jobs of a batch, and failures known before running (two inputs, one output).

    Raises
    ------
    MocapError
        For a source that names nothing, an unknown writer, a read option no
        reader declares, or no input at all.
    """
    reg = get_registry()
    writer, out_ext = writer_for_batch(to)
    extensions = sorted({e.lower() for p in reg.readers.values() for e in p.item.extensions})
    known = {k for p in reg.readers.values() for k in p.item.options}
    unknown = sorted(set(read_options) - known)
    if unknown:
        raise OptionError(f"unknown read option {', '.join(unknown)} "
                          f"(readers declare: {', '.join(sorted(known)) or 'none'})")
    _refuse_out_holding_sources(sources, out)
    pairs = expand_sources(sources, extensions)
    if not pairs:
        raise MocapError(f"no input files in {', '.join(os.fspath(s) for s in sources)} "
                         f"(extensions: {' '.join(extensions)})")
    out_resolved = out.resolve()
    jobs: list[Job] = []
    early: list[BatchResult] = []
    seen_src: set[Path] = set()
    owner: dict[Path, str] = {}
    for file, root in pairs:
        real = file.resolve()
        below = out_resolved in real.parents and out_resolved not in (root.resolve(), *root.resolve().parents)
        if real in seen_src or below:
            continue  # named twice, or an output of this very batch inside a source folder
        seen_src.add(real)
        rel = file.absolute().relative_to(root.absolute())
        ext = _match_extension(rel.name, extensions) or rel.suffix
        dst = out / rel.parent / (rel.name[: len(rel.name) - len(ext)] + out_ext)
        src = str(file.absolute())
        if dst in owner:
            early.append(BatchResult(src, str(dst), "failed", f"output {dst} is also the output of {owner[dst]}"))
            continue
        owner[dst] = src
        try:
            ropts = _split_read_options(file, read_options)
        except MocapError as exc:
            early.append(BatchResult(src, str(dst), "failed", str(exc)))
            continue
        jobs.append(Job(src, str(dst), writer, method, ropts, dict(write_options), dict(compress_options),
                        None if frames is None else (int(frames[0]), int(frames[1])), bool(skip_rest_pose)))
    return jobs, early


def _refuse_out_holding_sources(sources: Sequence[str | os.PathLike[str]], out: Path) -> None:
    """A folder (or glob) source must not be ``out`` or inside it.

    The outputs would mirror the inputs into the same tree: a later run would take them as
    inputs, and skipping them would silently do nothing. Files named one by one may be
    written beside themselves (like ``convert``).
    """
    out_resolved = out.resolve()
    for source in sources:
        text = os.fspath(source)
        path = Path(text)
        root = path if path.is_dir() else _glob_root(text) if not path.is_file() and _MAGIC.search(text) else None
        if root is None:
            continue
        real = root.resolve()
        if out_resolved == real or out_resolved in real.parents:
            raise MocapError(f"{out}: the output folder {'is' if out_resolved == real else 'holds'} the source "
                             f"folder {text}; the outputs would mix with the inputs (and be read as inputs by "
                             "the next run): choose an --out outside it")


def settings_key(to: str, method: str | None, *option_sets: Mapping[str, Any] | None) -> str:
    """A short hash of everything that shapes an output; a change means redo."""
    doc = json.dumps([to, method, *[dict(o or {}) for o in option_sets]], sort_keys=True, default=str)
    return hashlib.sha256(doc.encode()).hexdigest()[:16]


_ENTRY_KEYS = {"dst", "src", "settings", "src_mtime_ns", "src_size", "dst_mtime_ns", "dst_size", "result"}


class Manifest:
    """The completion record of an output folder (see the module docstring)."""

    def __init__(self, out: Path) -> None:
        self.out = out
        self.path = out / MANIFEST_NAME
        self.entries: dict[str, dict[str, Any]] = {}
        if self.path.exists():
            for line in self.path.read_text(encoding="utf-8", errors="replace").splitlines():
                try:
                    entry = json.loads(line)
                    if _ENTRY_KEYS <= entry.keys():
                        self.entries[entry["dst"]] = entry
                except (ValueError, AttributeError, TypeError):
                    continue  # a line cut short by a kill
            self._compact()
        self._fh = open(self.path, "a", encoding="utf-8")

    def _compact(self) -> None:
        tmp = self.path.with_name(self.path.name + ".tmp")
        tmp.write_text("".join(json.dumps(e) + "\n" for e in self.entries.values()), encoding="utf-8")
        os.replace(tmp, self.path)

    def _rel(self, dst: str) -> str:
        return Path(dst).relative_to(self.out).as_posix()

    def completed(self, job: Job, key: str) -> dict[str, Any] | None:
        """The recorded result of ``job`` if its outputs are still the ones recorded, else None.

        Every file the job wrote (side files too) must still have the recorded
        size and time, every file it read (the input, a skeleton, a sidecar)
        too, and no output may be older than an input.
        """
        entry = self.entries.get(self._rel(job.dst))
        if entry is None or entry.get("src") != job.src or entry.get("settings") != key:
            return None
        files = entry.get("files") or {job.dst: [entry["dst_mtime_ns"], entry["dst_size"]],
                                        job.src: [entry["src_mtime_ns"], entry["src_size"]]}
        read = set(entry.get("inputs") or [job.src])
        try:
            now = {path: [os.stat(path).st_mtime_ns, os.stat(path).st_size] for path in files}
        except OSError:
            return None
        if now != files:
            return None
        newest_input = max(now[p][0] for p in files if p in read)
        oldest_output = min(now[p][0] for p in files if p not in read)
        return entry["result"] if oldest_output >= newest_input else None

    def record(self, result: BatchResult, key: str) -> None:
        """Append the completed ``result``; durable before the next job is reported."""
        outputs = result.outputs or (result.dst,)
        inputs = result.inputs or (result.src,)
        files = {path: [os.stat(path).st_mtime_ns, os.stat(path).st_size] for path in (*outputs, *inputs)}
        s, d = files[result.src] if result.src in files else files[inputs[0]], files[outputs[0]]
        entry: dict[str, Any] = {
            "dst": self._rel(result.dst), "src": result.src, "settings": key,
            "src_mtime_ns": s[0], "src_size": s[1], "dst_mtime_ns": d[0], "dst_size": d[1],
            "files": files, "inputs": list(inputs),
            "result": result.as_dict(),
        }
        self.entries[entry["dst"]] = entry
        self._fh.write(json.dumps(entry) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        self._fh.close()


class OutputLock:
    """An exclusive lock on an output folder, so two batches never sweep each other's files."""

    def __init__(self, out: Path) -> None:
        self.path = out / LOCK_NAME
        self._fh: TextIO | None = None

    def __enter__(self) -> OutputLock:
        try:
            import fcntl
        except ImportError:  # Windows: no advisory locks; documented
            return self
        import time

        deadline = time.monotonic() + 3.0
        while True:
            fh = open(self.path, "a+")
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except OSError:
                holder = _lock_holder(fh)
                fh.close()
            # The lock file names the batch that took it. If that process is gone, the lock is held
            # only by workers it left behind (they inherited it): they die with it on Linux, so
            # wait a moment; then a fresh lock file replaces the stale one.
            if holder is None or _alive(holder):
                raise MocapError(f"{self.path.parent}: another batch is writing into this folder"
                                 + (f" (process {holder})" if holder else ""))
            if time.monotonic() > deadline:
                try:
                    os.unlink(self.path)
                except FileNotFoundError:
                    pass
                deadline = float("inf")  # one takeover only
            time.sleep(0.1)
        fh.seek(0)
        fh.truncate()
        fh.write(f"{os.getpid()}\n")
        fh.flush()
        self._fh = fh  # held until __exit__
        return self

    def __exit__(self, *exc: object) -> None:
        if self._fh is not None:
            self._fh.close()  # closing releases the lock


def _lock_holder(fh: TextIO) -> int | None:
    """The pid written in a lock file, or None (an old lock file without one)."""
    try:
        fh.seek(0)
        text = fh.read(32).strip()
        return int(text) if text.isdigit() else None
    except (OSError, ValueError):
        return None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    try:  # a zombie (killed, not yet reaped) is gone too
        with open(f"/proc/{pid}/stat", encoding="ascii") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return True


def sweep_partials(out: Path, dsts: Sequence[str]) -> list[Path]:
    """Delete staging files a killed run left beside the planned outputs; returns them."""
    removed = []
    for folder in sorted({Path(d).parent for d in dsts}):
        if not folder.is_dir() or not (folder == out or out in folder.parents):
            continue
        for entry in os.scandir(folder):
            ours = _PARTIAL.match(entry.name) or (is_partial_name(entry.name) and not writer_alive(entry.name))
            if entry.is_file() and ours:
                os.unlink(entry.path)
                removed.append(Path(entry.path))
    return removed
