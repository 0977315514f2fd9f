"""The hooks a plugin implements, and the descriptors they return.

A plugin is a module (or object) with functions marked ``@hookimpl``, named by
the ``mocapcompress`` entry-point group of its distribution::

    # pyproject.toml of a third-party plugin
    [project.entry-points.mocapcompress]
    mocapcompress-myformat = "mocapcompress_myformat"

    # mocapcompress_myformat/__init__.py
    from mocapcompress import Writer, hookimpl

    @hookimpl
    def mocap_writers():
        return [Writer(name="myformat", extensions=(".my",), write=_write)]

Every hook returns a list of descriptors; the host collects them from all
plugins, checks for clashes and builds the format registry.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pluggy

if TYPE_CHECKING:
    from mocapcompress.model import Clip, KeyframedClip

__all__ = ["hookspec", "hookimpl", "Option", "Reader", "Writer", "Compressor", "PROJECT"]

PROJECT = "mocapcompress"
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)

PathLike = str | os.PathLike[str]


@dataclass(frozen=True)
class Option:
    """A keyword option a reader, writer or compressor accepts.

    Parameters
    ----------
    type : {bool, int, float, str}
        Values given as text on the CLI (``--option key=value``) are converted
        with this type; ``bool`` accepts true/false/yes/no/1/0.
    default : Any
        Value used when the option is not given.
    help : str
        One line for ``mocapcompress formats --options`` and the docs.
    """

    type: type
    default: Any
    help: str


@dataclass(frozen=True)
class Reader:
    """A format a clip can be read from.

    ``read(path, **options)`` returns a :class:`~mocapcompress.model.Clip` or a
    :class:`~mocapcompress.model.KeyframedClip` (for formats that store keys)
    and raises :class:`~mocapcompress.errors.FormatError` for bad input.
    ``sniff(head)`` gets the first 4096 bytes and says whether they look like
    this format; it must be cheap and never raise. ``side_files(path)`` lists
    the other files a read of ``path`` may open (a sidecar, a skeleton), so the
    host never lets a conversion overwrite them.

    A format that holds several animations of one skeleton (glTF, USD) lists
    their names, in file order, with ``animations(path, **options)``; its
    ``read`` then takes an ``animation`` option (a name or an index) and puts
    the name it read in ``metadata["animation"]``. ``convert`` compresses each
    animation on its own and hands them all to a writer that takes several.

    The clip ``read`` returns may say which way is up (``metadata["up_axis"]``
    and ``"up_axis:source"``, see :mod:`mocapcompress.orientation`) and what
    a scene unit is (``metadata["unit"]`` and ``"unit:source"``, see
    :mod:`mocapcompress.units`); the host guesses the unit when it does not.
    """

    name: str
    extensions: tuple[str, ...]
    read: Callable[..., Clip | KeyframedClip]
    sniff: Callable[[bytes], bool] | None = None
    options: Mapping[str, Option] = field(default_factory=dict)
    description: str = ""
    side_files: Callable[[Path], Sequence[Path]] | None = None
    animations: Callable[..., Sequence[str]] | None = None


@dataclass(frozen=True)
class Writer:
    """A format a sparse clip can be written to.

    ``write(path, kclip, *, stage, **options)`` writes the file ``path`` (and
    any side files, such as a ``.bin`` buffer or a sidecar) from a
    :class:`~mocapcompress.model.KeyframedClip`. It must not create files
    itself: ``stage(final_path)`` returns a temporary path next to
    ``final_path`` to write into, and the host moves every staged file into
    place only once ``write`` has returned, or removes them all if it raised.
    So a failed write never leaves a partial file, and an existing output is
    only ever replaced by a complete one. Content that names a side file
    (a glTF buffer URI) uses the final name. The main file is moved into place
    last, unless the writer calls ``stage.first(final_path)`` for a file that
    records the digests of the others (a ``.gltf`` naming its ``.bin``'s
    SHA-256), so a kill between the renames leaves a pair its reader detects.

    ``up_axis`` is the axis the format is up along by definition (glTF:
    ``"Y"``); the host turns every clip to it (rotating the roots, see
    :func:`mocapcompress.orientation.reorient`) before ``write`` sees it.
    A writer that sets ``many_animations`` also gets ``others=``, a tuple of
    further :class:`~mocapcompress.model.KeyframedClip` of the same skeleton
    (each named by ``metadata["animation"]``), when the input held several.
    ``records_stats`` says whether the file can hold ``metadata["compress:stats"]``:
    when a conversion measures the written file's own error, only such a
    writer is called again to record it.
    """

    name: str
    extensions: tuple[str, ...]
    write: Callable[..., None]
    options: Mapping[str, Option] = field(default_factory=dict)
    description: str = ""
    up_axis: str | None = None
    many_animations: bool = False
    records_stats: bool = True


@dataclass(frozen=True)
class Compressor:
    """A key-frame selection method.

    ``select(clip, **options)`` returns the method's own key frames, shape
    (K,), sorted and including the first and last frame. ``rank(clip,
    **options)``, when given, returns a priority per frame, shape (F,), higher
    meaning more important; the host uses it for exact key budgets
    (``ratio=``). Methods without ``rank`` get budgets by greedy error-driven
    insertion. A method that works on world joint positions sets
    ``needs_positions``: ``select`` then also gets ``positions=`` (F, J, 3), the
    forward kinematics the host computes once per compression anyway.
    """

    name: str
    select: Callable[..., Any]
    rank: Callable[..., Any] | None = None
    options: Mapping[str, Option] = field(default_factory=dict)
    description: str = ""
    needs_positions: bool = False


@hookspec
def mocap_readers() -> list[Reader]:  # type: ignore[empty-body]
    """Return the readers this plugin provides."""


@hookspec
def mocap_writers() -> list[Writer]:  # type: ignore[empty-body]
    """Return the writers this plugin provides."""


@hookspec
def mocap_compressors() -> list[Compressor]:  # type: ignore[empty-body]
    """Return the key-frame compressors this plugin provides."""
