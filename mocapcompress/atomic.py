"""All-or-nothing output: stage files next to their targets, then commit them together."""

from __future__ import annotations

import errno
import hashlib
import os
import re
import shutil
from collections.abc import Iterable
from pathlib import Path
from types import TracebackType
from typing import IO, Any

__all__ = ["OutputStage", "DigestWriter", "file_digest", "temp_name", "sweep_stale", "is_partial_name",
           "writer_alive", "memory_budget", "timeline_too_large", "BYTES_PER_JOINT_FRAME", "MEMORY_ENV"]

#: Longest final suffix kept on a temporary name (pxr picks the format by it); longer ones are dropped.
_MAX_SUFFIX = 16
# ".~{8 hex: the target name}.{writer pid, base 36}.{4 random}.{part|old}{suffix}": about 30 bytes
# whatever the target's length, so a legal 255-byte output name always has a legal temporary.
_TEMP = re.compile(r"^\.~(?P<name>[0-9a-f]{8})\.(?P<pid>[0-9a-z]{1,13})\.[0-9a-z]{4}\.(?P<kind>part|old)(\.[^.]*)?$")


def _base36(n: int) -> str:
    digits = "0123456789abcdefghijklmnopqrstuvwxyz"
    out = ""
    while True:
        n, r = divmod(n, 36)
        out = digits[r] + out
        if not n:
            return out


def _name_tag(target: Path) -> str:
    return hashlib.sha256(os.fsencode(target.name)).hexdigest()[:8]


def temp_name(target: Path, kind: str = "part") -> str:
    """A short hidden name for a temporary beside ``target``: its name's hash, this pid, the suffix last.

    The pid lets a later run tell a temporary of a killed writer (gone) from one being written now.
    """
    suffix = target.suffix if len(target.suffix) <= _MAX_SUFFIX else ""
    # 4 base-36 digits from the OS's random bytes (secrets would import random, hmac and bisect: ~1.5 ms)
    rand = _base36(int.from_bytes(os.urandom(8), "big") % 36**4).rjust(4, "0")
    return f".~{_name_tag(target)}.{_base36(os.getpid())}.{rand}.{kind}{suffix}"


def is_partial_name(name: str) -> bool:
    """True for a temporary name :class:`OutputStage` makes (``.part`` or ``.old``)."""
    return _TEMP.match(name) is not None


def writer_alive(name: str) -> bool:
    """Whether the process that made temporary ``name`` still runs (True when unknown: keep the file)."""
    m = _TEMP.match(name)
    if m is None:
        return True
    pid = int(m.group("pid"), 36)
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, OSError):
        return True  # alive under another user, or not ours to judge
    return True


def sweep_stale(targets: Iterable[str | os.PathLike[str]]) -> list[Path]:
    """Delete the temporaries a killed writer left for ``targets`` (same folder, same name); returns them.

    Only temporaries whose writer process is gone are removed, so a write
    running now in another process keeps its files.
    """
    removed: list[Path] = []
    by_folder: dict[Path, set[str]] = {}
    for t in targets:
        target = Path(t).absolute()
        by_folder.setdefault(target.parent, set()).add(_name_tag(target))
    for folder, tags in by_folder.items():
        try:
            entries = list(os.scandir(folder))
        except OSError:
            continue
        for entry in entries:
            m = _TEMP.match(entry.name)
            if m is None or m.group("name") not in tags or writer_alive(entry.name):
                continue
            try:
                if entry.is_file(follow_symlinks=False):
                    os.unlink(entry.path)
                    removed.append(Path(entry.path))
            except OSError:
                continue
    return removed


def _create_temp(target: Path, kind: str) -> Path:
    """A new empty file with a :func:`temp_name` beside ``target`` (mode 0600, like mkstemp)."""
    for _ in range(100):
        tmp = target.parent / temp_name(target, kind)
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp
    raise FileExistsError(errno.EEXIST, "no free temporary name", str(target))


def file_digest(path: str | os.PathLike[str]) -> str:
    """SHA-256 of a file's bytes, hex: what a main file records of its side file (or the reverse)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


class DigestWriter:
    """A file handle wrapper that hashes (SHA-256) everything written through it.

    For multi-file outputs that must stay paired under a kill at any instant:
    write the side file through it, record :attr:`hexdigest` in the main file
    (committed last), and have the reader compare :func:`file_digest` of the
    side file with the recorded value. A kill between the renames then pairs
    files whose digests disagree, which the reader reports instead of mixing
    old and new data. Text written is hashed as UTF-8 (open the file with
    ``encoding="utf-8", newline="\\n"``).
    """

    def __init__(self, fh: IO[Any]) -> None:
        self._fh = fh
        self._hash = hashlib.sha256()

    def write(self, data: str | bytes) -> int:
        self._hash.update(data.encode("utf-8") if isinstance(data, str) else data)
        return self._fh.write(data)

    def writelines(self, chunks: Iterable[str | bytes]) -> None:
        for c in chunks:
            self.write(c)

    @property
    def hexdigest(self) -> str:
        return self._hash.hexdigest()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


class OutputStage:
    """A set of output files written to temporary paths and moved into place together.

    Use as a context manager; calling the stage with a final path returns the
    temporary path to write to::

        with OutputStage() as stage:
            stage(target).write_bytes(data)
            stage.remove(stale_side_file)      # deleted only if the whole write succeeds
        # target now holds data; on an exception nothing was created, replaced or removed

    The temporary file lives in the target's folder, so each final
    :func:`os.replace` is an atomic rename on the same file system. Committing
    several files cannot be one atomic step, so :meth:`commit` checks every
    target first, keeps a hard link to each file it replaces, and puts the old
    files back if a later step fails: the folder ends up either all new or all
    as it was.
    """

    def __init__(self) -> None:
        self._staged: dict[Path, Path] = {}
        self._removals: list[Path] = []
        self._first: set[Path] = set()

    def __call__(self, final: str | os.PathLike[str]) -> Path:
        target = Path(final).absolute()
        if target in self._staged:
            return self._staged[target]
        if target.is_dir():
            raise IsADirectoryError(errno.EISDIR, "a folder is in the way of the output", str(target))
        sweep_stale([target])  # temporaries a killed earlier write of this output left behind
        # Keep the real suffix last: some libraries (pxr) pick the format by extension.
        tmp = _create_temp(target, "part")
        self._staged[target] = tmp
        return tmp

    def final_of(self, path: str | os.PathLike[str]) -> Path | None:
        """The final path a staged temporary stands for (for messages), or None."""
        p = Path(path).absolute()
        for final, tmp in self._staged.items():
            if tmp == p:
                return final
        return None

    def remove(self, final: str | os.PathLike[str]) -> None:
        """Delete ``final`` at commit time (a stale side file the new output no longer has)."""
        target = Path(final).absolute()
        if target not in self._removals and target not in self._staged:
            self._removals.append(target)

    def first(self, final: str | os.PathLike[str]) -> None:
        """Move ``final`` into place before every other file at commit time.

        For a file that records the digests of the others (a ``.gltf`` naming its
        ``.bin``'s SHA-256): a kill between the renames then leaves the new file
        beside an old side file, which its reader detects, rather than an old
        file that may carry no digest beside a new side file.
        """
        self._first.add(Path(final).absolute())

    @property
    def targets(self) -> list[Path]:
        """The final paths staged so far."""
        return list(self._staged)

    def commit(self, last: str | os.PathLike[str] | None = None) -> None:
        """Move every staged file into place and apply the removals, or change nothing.

        Parameters
        ----------
        last : path, optional
            The target to move last (the main file, so side files it refers to
            are already in place when it appears), unless the writer asked for
            it :meth:`first`.
        """
        final = None if last is None else Path(last).absolute()
        order = sorted(self._staged, key=lambda t: 0 if t in self._first else 2 if t == final else 1)
        removals = [t for t in self._removals if t.exists()]
        for target in [*order, *removals]:
            if target.is_dir():
                raise IsADirectoryError(errno.EISDIR, "a folder is in the way of the output", str(target))
        mode = 0o666 & ~_umask()  # mkstemp makes 0600 files; outputs get the usual mode
        backups: dict[Path, Path | None] = {}  # target -> its old file (None: there was none)
        try:
            for target in [*order, *removals]:
                backups[target] = _keep_old(target)
                if target in self._staged:
                    os.chmod(self._staged[target], mode)
                    os.replace(self._staged[target], target)
                else:
                    os.unlink(target)
        except BaseException:
            for target, old in backups.items():
                if old is None:
                    if target in self._staged and target.exists():
                        os.unlink(target)
                elif target.exists() and os.path.samefile(old, target):
                    os.unlink(old)  # never replaced; rename() between two links of one file is a no-op
                else:
                    os.replace(old, target)
            self.discard()
            raise
        for old in backups.values():
            if old is not None:
                os.unlink(old)
        self._staged.clear()
        self._removals.clear()

    def discard(self) -> None:
        """Remove every staged temporary file and forget the removals."""
        for tmp in self._staged.values():
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
        self._staged.clear()
        self._removals.clear()

    def __enter__(self) -> OutputStage:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.discard()


def _keep_old(target: Path) -> Path | None:
    """A second name for ``target``'s current file, so it can be put back; None if there is none."""
    if not target.exists():
        return None
    keep = _create_temp(target, "old")
    os.unlink(keep)
    try:
        os.link(target, keep)  # no copy: the old inode survives the replace under this name
    except OSError:
        shutil.copy2(target, keep)  # file systems without hard links
    return Path(keep)


# -- memory bounds ----------------------------------------------------------------------------
# Readers size their arrays from numbers in the file (a frame count, a last time sample); a
# 24 KB file can claim 10^12 frames. They check the claim against this budget before allocating.

#: Bytes per joint per frame that a conversion holds at its peak: the dense clip's rotations and
#: translations (56), scales (24), the reconstruction sample() builds (56), forward kinematics'
#: world rotations and positions for both (2 x 56) and the compressor's working arrays.
BYTES_PER_JOINT_FRAME = 512
#: Environment variable overriding the budget (bytes), for tests and for machines shared by many.
MEMORY_ENV = "MOCAPCOMPRESS_MEMORY_LIMIT"


def memory_budget() -> int:
    """Bytes a conversion may use: ``MOCAPCOMPRESS_MEMORY_LIMIT``, else available RAM (and address-space limit)."""
    env = os.environ.get(MEMORY_ENV, "").strip()
    if env:
        try:
            return max(int(float(env)), 0)
        except (ValueError, OverflowError):
            pass
    budget = 0
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    budget = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError, IndexError):
        pass
    if not budget:
        try:
            budget = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            budget = 8 << 30
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_AS)[0]
        if soft != resource.RLIM_INFINITY:
            budget = min(budget, soft)
    except (ImportError, OSError, ValueError):
        pass
    return budget


def _size(n: float) -> str:
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("KB", 1e3)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n:.0f} bytes"


def timeline_too_large(frames: int, joints: int) -> str | None:
    """Why a ``frames`` x ``joints`` clip cannot be converted here (a sentence), or None when it fits.

    Readers raise a :class:`~mocapcompress.errors.FormatError` naming their file with this text
    before they allocate anything of that size.
    """
    need = float(frames) * max(int(joints), 1) * BYTES_PER_JOINT_FRAME
    budget = memory_budget()
    if need <= budget:
        return None
    return (f"a timeline of {frames} frames x {joints} joints would need about {_size(need)} to convert, "
            f"more than the {_size(budget)} available (set {MEMORY_ENV} to change the limit)")
