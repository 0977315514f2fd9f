"""The records of a batch: a :class:`Job` to run and the :class:`BatchResult` it gives.

Plain frozen data, so both pickle to a pool process or a Dask worker and back.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Job", "BatchResult"]


@dataclass(frozen=True)
class Job:
    """One conversion, as plain data that pickles to a pool process or a Dask worker."""

    src: str
    dst: str
    to: str
    method: str | None = None
    read_options: Mapping[str, Any] = field(default_factory=dict)
    write_options: Mapping[str, Any] = field(default_factory=dict)
    compress_options: Mapping[str, Any] = field(default_factory=dict)
    frames: tuple[int, int] | None = None
    skip_rest_pose: bool = False


@dataclass(frozen=True)
class BatchResult:
    """What happened to one input file.

    Attributes
    ----------
    src, dst : str
        Absolute input and output paths.
    status : {"ok", "failed", "skipped"}
        ``skipped``: already done (``resume``) or not run after a failure
        (``fail_fast``); ``error`` says which.
    error : str or None
        One line: the :class:`~mocapcompress.errors.MocapError` message, or
        ``ExceptionType: message`` for anything unexpected.
    frames, keys : int or None
        Frames converted (after ``frames`` and ``skip_rest_pose``) and keys
        written (None when unknown, e.g. a sparse input passed through unchanged).
    mean_error, max_error : float or None
        World joint position error, in ``error_unit``.
    error_unit : {"cm", "units"} or None
        ``cm`` when the unit is known (``unit_source`` says whether the file,
        the user or a guess gave it), else scene units.
    max_error_frame, max_error_joint : int or str or None
        Where ``max_error`` is (the frame counts the output's frames).
    unit_source : {"file", "user", "guess"} or None
    first_frame : int or None
        The source frame of the output's frame 0.
    rest_pose_dropped : bool or None
        Whether a leading rest pose frame was dropped (None: not asked).
    bytes : int or None
        Bytes of every file written.
    seconds : float
        Time spent on the job (0 for skipped files).
    outputs, inputs : tuple of str
        Every file the job wrote (the output first, then side files such as a
        sidecar or a ``.bin``) and every file it read (the input, then a
        skeleton or sidecar); ``--resume`` checks them all.
    """

    src: str
    dst: str
    status: str
    error: str | None = None
    frames: int | None = None
    keys: int | None = None
    mean_error: float | None = None
    max_error: float | None = None
    error_unit: str | None = None
    max_error_frame: int | None = None
    max_error_joint: str | None = None
    unit_source: str | None = None
    first_frame: int | None = None
    rest_pose_dropped: bool | None = None
    bytes: int | None = None
    seconds: float = 0.0
    outputs: tuple[str, ...] = ()
    inputs: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def as_dict(self) -> dict[str, Any]:
        """Plain JSON types (tuples as lists), for reports and the resume record."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in
                ((k, getattr(self, k)) for k in self.__dataclass_fields__)}
