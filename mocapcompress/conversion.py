"""Files meet the pipeline: :func:`read`, :func:`write`, :func:`convert`."""

from __future__ import annotations

import os
import re
import warnings
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from mocapcompress import metrics
from mocapcompress.atomic import OutputStage
from mocapcompress.compression.pipeline import compress, settings_of
from mocapcompress.compression.settings import CompressionSettings
from mocapcompress.errors import MocapError
from mocapcompress.host.hookspecs import Reader
from mocapcompress.host.options import resolve_options
from mocapcompress.host.registry import get_registry
from mocapcompress.metrics import CompressionStats
from mocapcompress.model import Clip, KeyframedClip
from mocapcompress.orientation import reorient
from mocapcompress.units import settle_unit

__all__ = ["read", "write", "convert", "Conversion", "Written", "to_keyframed", "is_a_compression"]

PathLike = str | os.PathLike[str]


class Written(NamedTuple):
    """One animation as :func:`convert` wrote it: what is known without measuring it.

    ``method`` is None when the input's own keys were kept (a sparse input
    passed through); ``rest_pose`` is what the rest pose test found (None when
    ``skip_rest_pose`` was not asked).
    """

    name: str
    method: str | None
    num_keys: int
    num_frames: int
    fps: float
    rest_pose: str | None = None


class Conversion(NamedTuple):
    """What :func:`convert` did: its stats, the files it wrote and the files it read.

    ``stats`` is the first animation's measurement, None when nothing was
    measured (``measure=False`` and no tolerance, contacts or report asked) or
    the input's own keys were passed through. ``animations`` has one
    ``(name, stats)`` pair per animation written, in file order, when the input
    held several (``stats`` is the first's). ``written`` has one
    :class:`Written` per animation, always, measured or not.
    """

    stats: CompressionStats | None
    outputs: tuple[Path, ...]
    inputs: tuple[Path, ...]
    animations: tuple[tuple[str, CompressionStats | None], ...] = ()
    written: tuple[Written, ...] = ()


def read(path: PathLike, format: str | None = None, **options: Any) -> Clip | KeyframedClip:
    """Read a motion file.

    Parameters
    ----------
    path : str or PathLike
    format : str, optional
        Reader name; by default resolved from the extension, then the content.
    **options
        The reader's own options (see ``mocapcompress formats --options``).

    Returns
    -------
    Clip or KeyframedClip
        Formats that store sparse keys (sparse BVH with its sidecar, USD time
        samples) come back as a :class:`KeyframedClip`; call ``.sample()`` for
        the dense clip. ``metadata["unit"]`` is always set: by the file, by a
        reader option (``unit=``), or guessed (``metadata["unit:source"]``
        says which, :func:`mocapcompress.units.settle_unit`).
    """
    path = Path(path)
    return _read_with(_reader_for(path, format), path, options)


def _reader_for(path: Path, format: str | None) -> Reader:
    """The reader for an existing file ``path`` (by name, extension, then content)."""
    if not path.is_file():
        raise MocapError(f"{path}: no such file" if not path.exists() else f"{path}: not a file")
    return get_registry().reader_for(path, format).item


def _read_with(reader: Reader, path: Path, options: dict[str, Any]) -> Clip | KeyframedClip:
    """``reader.read(path, **options)`` with the options checked and OS errors as MocapError."""
    opts = resolve_options(f"reader {reader.name!r}", reader.options, options)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            clip = reader.read(path, **opts)
    except MocapError:
        raise  # the error is the one line; numerical warnings on the way to it are noise
    except OSError as exc:
        raise MocapError(f"{path}: {exc.strerror or exc}") from exc
    _replay(path, caught)
    if isinstance(clip, KeyframedClip):
        _check_keys_finite(path, clip)
    return settle_unit(clip)  # the one unit decision: every writer and metric after this uses it


def _replay(path: Path, caught: list[warnings.WarningMessage]) -> None:
    """Re-issue a read's warnings; numpy's RuntimeWarnings (overflow in a product of huge values, one
    line each, without the file) become one warning naming the file: the read checked its result."""
    numeric = [w for w in caught if issubclass(w.category, RuntimeWarning)
               and re.match(r"(overflow|underflow|invalid value|divide by zero) encountered", str(w.message))]
    for w in caught:
        if w not in numeric:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if numeric:
        kinds = sorted({" ".join(str(w.message).split()) for w in numeric})
        warnings.warn(f"{path}: numerical warnings while reading ({'; '.join(kinds)}); the values read are finite",
                      RuntimeWarning, stacklevel=4)


def _check_keys_finite(path: Path, kclip: KeyframedClip) -> None:
    """A Clip checks its own values; a KeyframedClip may carry NaN (writers refuse it), a read one may not."""
    for what in ("rotations", "translations", "scales"):
        arr = getattr(kclip, what)
        if arr is not None and not np.all(np.isfinite(arr)):
            k, j = np.argwhere(~np.isfinite(arr))[0][:2]
            raise MocapError(f"{path}: {what} has a non-finite value at key {k} (frame {kclip.keys[k]}), "
                             f"joint {kclip.skeleton.names[j]!r}")


def to_keyframed(clip: Clip | KeyframedClip) -> KeyframedClip:
    """A sparse clip as is, or a dense clip with every frame a key."""
    if isinstance(clip, KeyframedClip):
        return clip
    return clip.keyframed(np.arange(clip.num_frames))


def _exists(path: Path) -> bool:
    """``path.exists()``, False for a name the OS refuses (too long for the file system)."""
    try:
        return path.exists()
    except (OSError, ValueError):
        return False


class _GuardedStage(OutputStage):
    """An :class:`OutputStage` that refuses to replace or remove an input file (also through links)."""

    def __init__(self, inputs: tuple[Path, ...]) -> None:
        super().__init__()
        self._inputs = inputs

    def _refuse_inputs(self, target: Path) -> None:
        for src in self._inputs:
            same = os.path.samefile(target, src) if _exists(target) and _exists(src) else (
                target.absolute() == src.absolute()
            )
            if same:
                raise MocapError(f"{target}: refusing to write the output onto the input file {src}")

    def __call__(self, final: str | os.PathLike[str]) -> Path:
        self._refuse_inputs(Path(final))
        return super().__call__(final)

    def remove(self, final: str | os.PathLike[str]) -> None:
        self._refuse_inputs(Path(final))
        super().remove(final)


def _input_files(src: Path, reader: Reader, options: dict[str, Any] | None = None) -> tuple[Path, ...]:
    """The input, the side files its reader says it may read beside it, and every file an option names.

    Any text option whose value names an existing file (``skeleton=sk/skel.asf``,
    ``keys=walk.keys.json``) counts as an input: the reader may open it, so no
    output or side file may replace it.
    """
    side = list(reader.side_files(src)) if reader.side_files is not None else []
    for value in (options or {}).values():
        if isinstance(value, (str, os.PathLike)) and os.fspath(value):
            try:
                if Path(value).is_file():
                    side.append(Path(value))
            except (OSError, ValueError):  # a name the OS refuses (NUL, too long) is no file
                continue
    return (src, *map(Path, side))


def write(path: PathLike, clip: Clip | KeyframedClip, format: str | None = None, **options: Any) -> list[Path]:
    """Write ``clip`` to ``path``, all or nothing.

    The writer writes to temporary files beside the target; they replace the
    target (and its side files) only when the whole write succeeded, so an
    existing file is never lost or truncated by a failed write.

    Returns
    -------
    list of Path
        Every file written (the target first, then side files).
    """
    return _write(Path(path), clip, format, (), options)


def _write(path: Path, clip: Clip | KeyframedClip, format: str | None, inputs: tuple[Path, ...],
           options: dict[str, Any], others: tuple[KeyframedClip, ...] = ()) -> list[Path]:
    """:func:`write`, refusing to replace any of ``inputs`` with an output or side file.

    ``others`` are further animations for a writer with ``many_animations``.
    """
    provided = get_registry().writer_for(path, format)
    writer = provided.item
    opts = resolve_options(f"writer {writer.name!r}", writer.options, options)
    if not path.parent.is_dir():
        raise MocapError(f"{path}: the folder {path.parent} does not exist")
    try:
        takes = [_for_writer(k, writer.up_axis) for k in (clip, *others)]
    except ValueError as exc:  # an up axis in the metadata that no format knows
        raise MocapError(f"{path}: {exc}") from exc
    if len(takes) > 1:
        if not writer.many_animations:
            raise MocapError(f"{path}: writer {writer.name!r} holds one animation, {len(takes)} were given")
        opts["others"] = tuple(takes[1:])
    stage = _GuardedStage(inputs)
    try:
        writer.write(path, takes[0], stage=stage, **opts)
        written = stage.targets
        stage.commit(last=path)  # side files first: the main file never appears without them
    except OSError as exc:
        # Name the output the user asked for, never the temporary file standing in for it.
        where = (stage.final_of(exc.filename) if exc.filename else None) or path
        stage.discard()
        raise MocapError(f"{where}: {exc.strerror or exc}") from exc
    except BaseException:
        stage.discard()
        raise
    return written


def _for_writer(clip: Clip | KeyframedClip, up_axis: str | None) -> KeyframedClip:
    """The sparse clip a writer gets: its unit settled, turned to the format's up axis if it has one."""
    kclip = to_keyframed(settle_unit(clip))
    return kclip if up_axis is None else reorient(kclip, up_axis)


def convert(
    src: PathLike,
    dst: PathLike,
    *,
    from_format: str | None = None,
    to_format: str | None = None,
    method: str | CompressionSettings | None = None,
    read_options: dict[str, Any] | None = None,
    write_options: dict[str, Any] | None = None,
    report: PathLike | None = None,
    frames: tuple[int, int] | None = None,
    skip_rest_pose: bool = False,
    measure: bool = False,
    read_back: bool | None = None,
    **compress_options: Any,
) -> Conversion:
    """Read ``src``, compress it and write ``dst``.

    A sparse input (a :class:`KeyframedClip`) keeps its own keys unless a
    ``method`` (or budget option) is given, or its keys are samples rather
    than a key selection (every frame or every n-th frame, and not written
    by this tool; :func:`is_a_compression`). An input holding several
    animations (glTF, USD) has each compressed on its own; a writer that holds
    one animation gets the first (or the reader's ``animation=`` option's),
    with a warning that names the others.

    Parameters
    ----------
    method, **compress_options
        A compressor name and its and the host's options (see :func:`compress`),
        or complete :class:`~mocapcompress.compression.settings.CompressionSettings`;
        checked before the input is read.
    report : str or PathLike, optional
        Also write the saliency and error plots of this conversion there
        (``.png``, ``.svg``, ``.pdf``, or ``.html`` with the images embedded;
        needs the ``plot`` extra). Checked before any work is done.
    frames : (int, int), optional
        Keep frames ``START..END`` only (inclusive, 0-based), see :func:`mocapcompress.trim.trim`.
    skip_rest_pose : bool
        Drop a leading rest (T-) pose frame when the clip has one.
    measure : bool
        Measure each compression against its original (the error report,
        :func:`mocapcompress.metrics.measure`) and record the stats in the
        output (``compress:stats``). Off by default: the output then records
        what is known without measuring (``compress:method``,
        ``compress:params``, its keys and frames). A ``tolerance``, ``contacts``
        or a ``report`` measure anyway (the compression or the report needs the
        errors), once, and the stats are recorded and returned.
    read_back : bool, optional
        With the stats measured: also read the written file back with its format's reader and
        measure its own playback against the same original (the stats' ``file_*``: what the
        writer's rounding and per-channel keys add to the compression's error), then write the
        file once more so that it records those numbers too (a writer whose format records no stats,
        ``Writer.records_stats`` false, is not called again). By default whenever the stats are
        measured; :func:`mocapcompress.batch` turns it off (its summaries are the compressions').

    Returns
    -------
    Conversion
        ``stats`` (None when nothing was measured or a sparse input was passed
        through), ``outputs`` (the target first, then side files), ``inputs``
        (``src`` and the side files its reader names that exist, e.g. a sidecar
        or a skeleton) and ``written`` (method, keys, frames per animation).
    """
    src, dst = Path(src), Path(dst)
    if dst.exists() and src.exists() and os.path.samefile(src, dst):
        raise MocapError(f"{dst}: refusing to write the output onto the input file")
    if report is not None:
        from mocapcompress.plot.report import check_report_path

        check_report_path(report)
    settings = settings_of(method, compress_options)  # a bad option fails before any file is read
    writer = get_registry().writer_for(dst, to_format).item  # an unknown output format fails before the reading
    reader = _reader_for(src, from_format)  # once: content sniffing reads the file's head
    read_opts = dict(read_options or {})
    takes = _takes(reader, src, read_opts, writer.many_animations)
    keep_keys = method is None and not compress_options
    # A tolerance or contacts stage holds its bound by measuring: the file then records the errors it holds.
    measure = measure or report is not None or settings.budget == "tolerance" or settings.contacts
    done: list[_Take] = []
    written: list[Written] = []
    for name, opts in takes:
        clip = _read_with(reader, src, opts)
        if frames is not None or skip_rest_pose:  # else trim() returns the clip itself: its module stays unloaded
            from mocapcompress.trim import trim

            clip = trim(clip, frames=frames, skip_rest_pose=skip_rest_pose, source=src)
        stats: CompressionStats | None = None
        reference: metrics.Reference | None = None
        if isinstance(clip, KeyframedClip) and keep_keys and is_a_compression(clip):
            kclip = clip
        else:
            dense = clip.sample() if isinstance(clip, KeyframedClip) else clip
            # Kept for the written file's measurement: the original's forward kinematics runs once for both.
            reference = metrics.Reference(dense) if measure else None
            kclip, stats = compress(dense, settings, measure=measure, reference=reference)
            kclip = _with_stats(kclip, stats, src)
        done.append(_Take(name, clip, kclip, stats, reference))
        written.append(_written(name, kclip, None if kclip is clip else settings.method))
    inputs = _input_files(src, reader, read_opts)
    write_opts = dict(write_options or {})
    outputs = _write(dst, done[0].kclip, to_format, inputs, write_opts, tuple(t.kclip for t in done[1:]))
    if (measure if read_back is None else read_back) and any(t.stats is not None for t in done):
        measured = _measure_file(dst, writer.name, src, done)
        if measured is not None and writer.records_stats:
            # The file again, now recording its own playback's error (the same animation data).
            try:
                outputs = _write(dst, measured[0].kclip, to_format, inputs, write_opts,
                                 tuple(t.kclip for t in measured[1:]))
            except Exception as exc:  # noqa: BLE001 - the first file stands, complete; only the record is missing
                warnings.warn(f"{exc}; {dst} records the compression's stats only", UserWarning, stacklevel=2)
        done = done if measured is None else measured
    clip, kclip, stats = done[0].clip, done[0].kclip, done[0].stats
    if report is not None:
        from mocapcompress.plot.report import write_report

        if stats is None:  # a sparse input passed through: measure it against its own reconstruction
            used = str(kclip.metadata.get("compress:method", "input keys"))
            stats = metrics.measure(kclip.sample(), kclip, method=used)
        write_report(report, clip, kclip, stats)
    animations = tuple((t.name, t.stats) for t in done) if len(done) > 1 else ()
    return Conversion(stats, tuple(outputs), tuple(p for p in inputs if p.exists()), animations, tuple(written))


class _Take(NamedTuple):
    """One animation of a conversion: the clip read (trimmed), what is written, its stats and reference."""

    name: str
    clip: Clip | KeyframedClip
    kclip: KeyframedClip
    stats: CompressionStats | None
    reference: metrics.Reference | None


def _measure_file(dst: Path, writer: str, src: Path, done: list[_Take]) -> list[_Take] | None:
    """``done`` with each measured take's stats extended by the written file's own playback (``file_*``).

    The file is read back with the reader of the ``writer``'s format (else the one its name or content
    selects), each animation by its index, and put on
    the original's skeleton, up axis and unit (:func:`~mocapcompress.alignment.align_to`). None when
    nothing was measured: the file stands, its stats are the compression's (with a warning, except
    for a format no installed reader reads).
    """
    from mocapcompress.alignment import align_to

    registry = get_registry()
    try:  # the writer's format first: with --to, the name need not say it
        reader = registry.reader_for(dst, writer if writer in registry.readers else None).item
    except MocapError:  # a format no installed reader reads (a plugin's writer alone): nothing to measure with
        return None
    if len(done) > 1 and reader.animations is None:
        warnings.warn(f"{dst}: its reader cannot pick each of its {len(done)} animations, so their own playback "
                      "is not measured; the stats are the compressions'", UserWarning, stacklevel=3)
        return None
    out: list[_Take] = []
    try:
        for index, take in enumerate(done):
            if take.stats is None or take.reference is None:
                out.append(take)  # the input's own keys, kept: nothing was compressed to compare
                continue
            opts = {"animation": str(index)} if len(done) > 1 else {}
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # whatever the reading says, the conversion said or wrote it
                back = _read_with(reader, dst, opts)
            played = align_to(back, take.reference.clip)
            stats = metrics.with_file_errors(take.stats, played, take.reference)
            out.append(take._replace(kclip=_with_stats(take.kclip, stats, src), stats=stats))
    except Exception as exc:  # noqa: BLE001 - a measurement on top of a finished conversion: it must not fail it
        warnings.warn(f"{dst}: could not read the written file back to measure its own playback ({exc}); "
                      "its stats are the compression's", UserWarning, stacklevel=3)
        return None
    return out if any(t.stats is not None and t.stats.file_mean_error is not None for t in out) else None


def _written(name: str, kclip: KeyframedClip, method: str | None) -> Written:
    rest = kclip.metadata.get("trim:rest_pose")
    return Written(name, method, kclip.num_keys, kclip.num_frames, float(kclip.fps),
                   None if rest is None else str(rest))


def is_a_compression(kclip: KeyframedClip) -> bool:
    """Whether ``kclip``'s keys are a key selection to keep rather than samples of a curve to compress.

    A file this tool wrote says so (``compress:method`` or ``compress:stats`` in its metadata). Other
    keys are samples when nearly all of them are one sampling step apart: keys on every frame, or on
    every n-th frame (an exporter sampling at a lower rate than the reader's grid), allowing a few
    odd intervals (a hole, a shorter last step; Fox.glb's Run has one of each). Keys at uneven,
    mostly wider intervals were chosen, by a key-frame tool or an animator.
    """
    if "compress:method" in kclip.metadata or "compress:stats" in kclip.metadata:
        return True
    gaps = np.diff(kclip.keys)
    if gaps.size < 2:
        return bool(gaps.size == 1 and gaps[0] > 1)  # two keys far apart were chosen; a 2-frame clip was not
    _, counts = np.unique(gaps, return_counts=True)  # the sampling step is the most common interval
    return bool(counts.max() < SAMPLED_SHARE * gaps.size)


#: Share of key intervals that must be one step to count as samples (:func:`is_a_compression`).
SAMPLED_SHARE = 0.75


def _takes(reader: Reader, src: Path, options: dict[str, Any], many: bool) -> list[tuple[str, dict[str, Any]]]:
    """``(name, read options)`` for each animation of ``src`` to convert: all of them when the reader lists
    several, no ``animation`` option was given and the writer holds several; else the one the options name."""
    if reader.animations is None or options.get("animation") not in (None, ""):
        return [("", options)]
    names = list(reader.animations(src, **{k: v for k, v in options.items() if k != "animation"}))
    if len(names) <= 1:
        return [("", options)]
    if not many:
        listed = ", ".join(repr(n) for n in names)
        warnings.warn(f"{src}: holds {len(names)} animations ({listed}); the output format holds one, so only "
                      f"the first is written (choose another with -o animation=NAME)", stacklevel=3)
        return [(names[0], {**options, "animation": "0"})]
    return [(name, {**options, "animation": str(i)}) for i, name in enumerate(names)]


#: Stats fields a written file never records (see :func:`_with_stats`).
_NOT_EMBEDDED = frozenset({"seconds", "bytes", "every_frame_bytes"})
_ONLY_WHEN_SET = frozenset({"rest_pose_dropped", "rest_pose"})


def _with_stats(kclip: KeyframedClip, stats: CompressionStats | None, src: Path) -> KeyframedClip:
    """``kclip`` with its source's name and, when it was measured, its stats (``compress:stats``).

    Unmeasured, the file records what the compression put in the metadata (``compress:method``,
    ``compress:params``) and the writer what the clip holds (its keys and frames): no stats key at all,
    rather than one without errors that a reader could take for a measurement.
    """
    if stats is None:
        return kclip.with_metadata(source=str(src.name))
    # Timings differ run to run, and the sizes are not known until the file is written: leaving them
    # out keeps a conversion byte-for-byte reproducible. Trimming fields are recorded only when asked.
    embedded = {k: v for k, v in stats.as_dict().items()
                if k not in _NOT_EMBEDDED and not ((k in _ONLY_WHEN_SET or k.startswith("file_")) and v is None)}
    return kclip.with_metadata(**{"source": str(src.name), "compress:stats": embedded})
