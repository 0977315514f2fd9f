"""Batch conversion of whole libraries: find the files, convert each, keep going, report.

:func:`batch` plans one job per input file (output tree mirroring the input
tree), runs the jobs in-process (``jobs=1``), on a local process pool
(default) or on a Dask cluster, and returns one :class:`BatchResult` per
file. A file that fails is recorded with a one-line reason and the batch goes
on (unless ``fail_fast``).

Nothing half-written survives: every output is staged and renamed by
:func:`mocapcompress.conversion.write`, and a completion record
(:class:`~mocapcompress.batching.plan.Manifest`) says which outputs a finished
job produced, so ``resume`` never trusts a file merely because it exists.
"""

from __future__ import annotations

import os
import time
from collections import deque
from collections.abc import Callable, Generator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import replace
from pathlib import Path
from typing import Any

from mocapcompress import conversion
from mocapcompress.batching.jobs import BatchResult, Job
from mocapcompress.batching.plan import Manifest, OutputLock, plan_jobs, settings_key, sweep_partials
from mocapcompress.errors import MissingDependencyError, MocapError
from mocapcompress.metrics import stats_fields

__all__ = ["BatchResult", "Job", "batch", "run_job"]

PathLike = str | os.PathLike[str]


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    first = text[0] if text else ""
    return first if isinstance(exc, MocapError) else f"{type(exc).__name__}: {first}".rstrip(": ")


def run_job(job: Job) -> BatchResult:
    """Convert one file; never raises for a bad file (the result says what went wrong).

    This is what runs on a pool process or a Dask worker: ``job`` holds only
    paths and plain options, the result is a plain dataclass.
    """
    start = time.perf_counter()
    try:
        Path(job.dst).parent.mkdir(parents=True, exist_ok=True)
        done = conversion.convert(
            job.src,
            job.dst,
            to_format=job.to,
            method=job.method,
            read_options=dict(job.read_options),
            write_options=dict(job.write_options),
            frames=job.frames,
            skip_rest_pose=job.skip_rest_pose,
            measure=True,  # the per-file summary reports the errors (metrics measures in blocks of frames)
            read_back=False,  # the compressions' errors: reading each output back costs 30-55% more per file
            **dict(job.compress_options),
        )
    except Exception as exc:  # noqa: BLE001 - one bad file must not stop the batch
        return BatchResult(job.src, job.dst, "failed", _one_line(exc), seconds=time.perf_counter() - start)
    stats = done.stats
    size = sum(os.stat(p).st_size for p in done.outputs)
    result = BatchResult(job.src, job.dst, "ok", seconds=time.perf_counter() - start, bytes=size,
                         outputs=tuple(map(str, done.outputs)), inputs=tuple(map(str, done.inputs)))
    if stats is None:
        return result
    fields = stats_fields(stats)  # the same numbers and units as convert --stats json
    return replace(
        result,
        frames=fields["frames"],
        keys=fields["keys"],
        mean_error=fields["mean_error"],
        max_error=fields["max_error"],
        error_unit=fields["error_unit"],
        max_error_frame=fields["max_error_frame"],
        max_error_joint=fields["max_error_joint"],
        unit_source=fields["unit_source"],
        first_frame=fields["first_frame"],
        rest_pose_dropped=fields["rest_pose_dropped"],
    )


# -- executors: each yields results as jobs finish and stops early on request ---------------------


def _run_inline(jobs: Sequence[Job], on_start: Callable[[Job], None]) -> Generator[BatchResult, None, None]:
    for job in jobs:
        on_start(job)
        yield run_job(job)


def _die_with_parent() -> None:
    """Pool initializer: the worker gets SIGKILL when the batch process dies (Linux ``PR_SET_PDEATHSIG``).

    A worker outliving a killed batch would keep converting and hold the output folder's lock
    (inherited across fork), so ``--resume`` could not start. Elsewhere a no-op: there the
    stale-lock check in :class:`~mocapcompress.batching.plan.OutputLock` still lets a resume in
    once the batch process is gone.
    """
    import sys

    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes
        import signal

        libc = ctypes.CDLL(None, use_errno=True)
        PR_SET_PDEATHSIG = 1
        libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        if os.getppid() == 1:  # the parent died before prctl took effect
            os._exit(1)
    except (OSError, AttributeError):
        pass


def _pool_pass(
    queue: deque[Job], workers: int, on_start: Callable[[Job], None]
) -> Generator[BatchResult, None, list[Job]]:
    """Run jobs from ``queue`` on a fresh pool until it is empty or the pool breaks.

    At most ``2 * workers`` jobs are in flight, so a break (a worker killed,
    out of memory, crashed in C code) leaves few suspects. Returns them.
    """
    with ProcessPoolExecutor(max_workers=workers, initializer=_die_with_parent) as pool:
        pending: dict[Future[BatchResult], Job] = {}
        try:
            while queue or pending:
                while queue and len(pending) < 2 * workers:
                    try:
                        pending[pool.submit(run_job, queue[0])] = queue[0]
                        on_start(queue[0])  # submitted: running or next in line
                    except BrokenProcessPool:
                        if not pending:
                            return []  # nothing in flight to blame: the caller starts a new pool
                        break  # the in-flight jobs report the break below
                    queue.popleft()
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                broken = False
                for fut in done:
                    try:
                        result = fut.result()
                    except BrokenProcessPool:
                        broken = True
                        continue
                    pending.pop(fut)
                    yield result
                if broken:
                    return list(pending.values())
        finally:
            for fut in pending:
                fut.cancel()
            pool.shutdown(wait=True, cancel_futures=True)
    return []


def _run_pool(
    jobs: Sequence[Job], workers: int, on_start: Callable[[Job], None]
) -> Generator[BatchResult, None, None]:
    queue = deque(jobs)
    while queue:
        suspects = yield from _pool_pass(queue, workers, on_start)
        for job in suspects:
            # Alone on a pool of one, a crash is pinned on the job that causes it. A pool that broke
            # before the job was even submitted leaves it in `single`: that too is a failure, never
            # a job without a result.
            single = deque([job])
            if (yield from _pool_pass(single, 1, on_start)) or single:
                yield BatchResult(job.src, job.dst, "failed", "worker process died (killed, out of memory or crashed)")


def _require_distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise MissingDependencyError("distributed", "dask", "batch conversion on Dask (--dask)") from None
    return distributed


def _dask_client(address: str, workers: int | None):
    distributed = _require_distributed()
    if address == "local":
        import logging

        cluster = distributed.LocalCluster(
            n_workers=workers or 2,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        )
        return distributed.Client(cluster), cluster
    try:
        return distributed.Client(address, timeout="20s"), None
    except (OSError, ValueError) as exc:  # refused, timed out, or not an address
        raise MocapError(f"cannot reach the Dask scheduler at {address!r}: {exc}") from exc


def _run_dask(jobs: Sequence[Job], address: str, workers: int | None) -> Generator[BatchResult, None, None]:
    import distributed

    client, cluster = _dask_client(address, workers)
    try:
        # pure=False: the same job twice (after a change on disk) must run again.
        futures = client.map(run_job, list(jobs), pure=False)
        by_key = {f.key: job for f, job in zip(futures, jobs, strict=True)}
        try:
            for fut in distributed.as_completed(futures):
                try:
                    yield fut.result()
                except Exception as exc:  # noqa: BLE001 - a lost worker fails its job only
                    job = by_key[fut.key]
                    yield BatchResult(job.src, job.dst, "failed", f"dask: {_one_line(exc)}")
        finally:
            client.cancel(futures)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# -- the public entry point ---------------------------------------------------------------------


def batch(
    sources: PathLike | Sequence[PathLike],
    out: PathLike,
    to: str,
    *,
    method: str | None = None,
    jobs: int | None = None,
    dask: str | None = None,
    resume: bool = False,
    fail_fast: bool = False,
    report: PathLike | None = None,
    write_options: dict[str, Any] | None = None,
    read_options: dict[str, Any] | None = None,
    progress: Any = None,
    frames: tuple[int, int] | None = None,
    skip_rest_pose: bool = False,
    **compress_options: Any,
) -> list[BatchResult]:
    """Convert every motion file under ``sources`` into ``out``.

    Parameters
    ----------
    sources : path or sequence of paths
        Files, folders (searched recursively for the readers' extensions; ASF
        skeletons and sidecars are not inputs) and globs (``lib/**/*.bvh``).
        Each output keeps its path relative to its source root.
    out : path
        Output folder (created). Holds the completion record
        ``.mocapcompress-batch.jsonl``.
    to : str
        Writer name (or one of its extensions, such as ``glb``); outputs get
        the writer's first extension.
    method, **compress_options
        Passed to :func:`mocapcompress.conversion.convert` for every file.
    jobs : int, optional
        Worker processes (default ``os.cpu_count()``); 1 runs in this process.
        With ``dask="local"`` the number of Dask workers (default 2).
    dask : str, optional
        ``"local"`` for a :class:`distributed.LocalCluster`, else a scheduler
        address (``tcp://host:8786``). Workers must see the same paths.
    resume : bool
        Skip outputs that a previous batch completed (recorded in the
        completion record, same settings, unchanged since) and that are newer
        than their input.
    fail_fast : bool
        Stop at the first failure; jobs not run are ``skipped``.
    report : path, optional
        Write every result and the summary as JSON.
    read_options : dict, optional
        Reader options; each file's reader gets those it declares (an option
        no reader declares is an error).
    frames, skip_rest_pose
        Passed to :func:`mocapcompress.conversion.convert` for every file: the
        source frames START..END of each, its leading rest pose dropped (a file
        shorter than the range fails with its frame count).
    progress : object, optional
        Something with ``start(total)``, ``started(job)``, ``finished(result,
        done, total)`` and ``close(results)`` (see :mod:`mocapcompress.batching.progress`),
        or a plain callable ``(result, done, total)``. The library prints
        nothing by itself.

    Returns
    -------
    list of BatchResult
        One per planned input, in input order.
    """
    if isinstance(sources, (str, os.PathLike)):
        sources = [sources]
    if dask:
        _require_distributed()  # before touching anything
    out = Path(out).absolute()
    planned, early = plan_jobs(
        sources, out, to,
        method=method,
        read_options=read_options or {},
        write_options=write_options or {},
        compress_options=compress_options,
        frames=frames,
        skip_rest_pose=skip_rest_pose,
    )
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise MocapError(f"{out}: cannot create the output folder: {exc.strerror or exc}") from exc
    results: dict[tuple[str, str], BatchResult] = {(r.src, r.dst): r for r in early}
    reporter = _Reporter(progress, len(planned) + len(early))
    with OutputLock(out):
        sweep_partials(out, [j.dst for j in planned])
        manifest = Manifest(out)
        # Trimming joins the key only when asked, so the records of earlier batches stay valid.
        trimming = {k: v for k, v in (("frames", frames), ("skip_rest_pose", skip_rest_pose)) if v}
        key = settings_key(to, method, read_options, write_options, compress_options, *([trimming] if trimming else []))
        todo = []
        for job in planned:
            done = _recorded_result(manifest.completed(job, key)) if resume else None
            if done is None:
                todo.append(job)
            else:
                results[job.src, job.dst] = replace(done, status="skipped", error="already done (resume)", seconds=0.0)
        for r in list(results.values()):
            reporter.finished(r)
        runs = _execute(todo, jobs, dask, reporter.started)
        try:
            for r in runs:
                results[r.src, r.dst] = r
                if r.ok:
                    manifest.record(r, key)
                reporter.finished(r)
                if fail_fast and r.status == "failed":
                    break
        finally:
            runs.close()  # stops the pool or cluster now, not when garbage-collected
            manifest.close()
            # A worker killed mid-write (a broken pool takes every worker down) leaves its
            # staging file; the jobs were retried, so the leftovers are garbage now.
            sweep_partials(out, [j.dst for j in todo])
    for job in todo:
        if (job.src, job.dst) not in results:
            results[job.src, job.dst] = BatchResult(job.src, job.dst, "skipped", "not run (--fail-fast)")
    final = [results[r.src, r.dst] for r in early] + [results[j.src, j.dst] for j in planned]
    reporter.close(final)
    if report is not None:
        from mocapcompress.batching.progress import write_report

        write_report(report, final)
    return final


def _recorded_result(fields: dict[str, Any] | None) -> BatchResult | None:
    """The result a record line kept, or None when there is none or it does not fit."""
    if not isinstance(fields, dict):
        return None
    known: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v
                             for k, v in fields.items() if k in BatchResult.__dataclass_fields__}
    try:
        return BatchResult(**known)
    except TypeError:  # written by another version, missing fields
        return None


def _execute(
    todo: Sequence[Job], jobs: int | None, dask: str | None, on_start: Callable[[Job], None]
) -> Generator[BatchResult, None, None]:
    if not todo:
        return
    if dask:
        yield from _run_dask(todo, dask, jobs)
        return
    workers = min(jobs or os.cpu_count() or 1, len(todo))
    yield from _run_inline(todo, on_start) if workers <= 1 else _run_pool(todo, workers, on_start)


class _Reporter:
    """Adapts the ``progress`` argument (object, callable or None)."""

    def __init__(self, progress: Any, total: int) -> None:
        self.progress, self.total, self.done = progress, total, 0
        if hasattr(progress, "start"):
            progress.start(total)

    def started(self, job: Job) -> None:
        if hasattr(self.progress, "started"):
            self.progress.started(job)

    def finished(self, result: BatchResult) -> None:
        self.done += 1
        if hasattr(self.progress, "finished"):
            self.progress.finished(result, self.done, self.total)
        elif callable(self.progress):
            self.progress(result, self.done, self.total)

    def close(self, results: list[BatchResult]) -> None:
        if hasattr(self.progress, "close"):
            self.progress.close(results)
