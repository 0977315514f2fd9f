"""The BVH reader maps large files (``_read.MAP_BYTES``) instead of reading them: the same clips and messages.

Every test here sets the threshold to 0, so the small fixtures and shared files are read through
the map as a 200,000-frame file is, and compares with the ordinary read (the threshold above any
file): the arrays to the bit, the metadata, the error messages, the sidecar checks.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from realdata import SHARED
from test_bvh_bad import BAD, GOLDEN, GOLDEN_SIDECAR

from mocapcompress import conversion
from mocapcompress.errors import FormatError
from mocapcompress.model import Clip, KeyframedClip
from mocapcompress_bvh import _read

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"


def _both(path: Path, monkeypatch: pytest.MonkeyPatch, **options: object) -> tuple[Clip | KeyframedClip, ...]:
    """``path`` read through the map and then read as bytes."""
    with monkeypatch.context() as m:
        m.setattr(_read, "MAP_BYTES", 0)
        mapped = conversion.read(path, **options)
    with monkeypatch.context() as m:
        m.setattr(_read, "MAP_BYTES", 1 << 62)
        plain = conversion.read(path, **options)
    return mapped, plain


def _same(a: Clip | KeyframedClip, b: Clip | KeyframedClip) -> None:
    assert type(a) is type(b)
    assert a.rotations.tobytes() == b.rotations.tobytes()
    assert a.translations.tobytes() == b.translations.tobytes()
    assert a.skeleton.names == b.skeleton.names and np.array_equal(a.skeleton.offsets, b.skeleton.offsets)
    assert a.fps == b.fps and a.metadata == b.metadata


@pytest.mark.parametrize("name", ["walk.bvh", "bvh_mixed_orders.bvh", "bvh_one_line.bvh", "bvh_line_endings.bvh"])
def test_mapped_fixture_reads_the_same(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    _same(*_both(FIXTURES / name, monkeypatch))


@pytest.mark.realdata
@pytest.mark.parametrize("name", sorted(p.name for p in (SHARED / "bvh").glob("*.bvh")) if SHARED.is_dir() else [])
def test_mapped_shared_bvh_reads_the_same(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _same(*_both(SHARED / "bvh" / name, monkeypatch))


@pytest.mark.parametrize("name, sidecar",
                         [(n, False) for n in sorted(GOLDEN)] + [(n, True) for n in sorted(GOLDEN_SIDECAR)])
def test_mapped_golden_message(name: str, sidecar: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    """Every golden message, the BVH's own and its sidecar's, through the map."""
    monkeypatch.setattr(_read, "MAP_BYTES", 0)
    path = BAD / name
    with pytest.raises(FormatError) as info:
        conversion.read(path)
    where, text = (path.with_name(path.stem + ".keys.json"), GOLDEN_SIDECAR[name]) if sidecar else (path, GOLDEN[name])
    assert str(info.value) == f"{where}:{text}"


def test_mapped_sparse_bvh_with_its_sidecar(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A sidecar names its BVH by hash: the map is hashed as the bytes were."""
    out = tmp_path / "walk.bvh"
    conversion.convert(FIXTURES / "walk.bvh", out)
    mapped, plain = _both(out, monkeypatch)
    assert isinstance(mapped, KeyframedClip)
    _same(mapped, plain)
    assert np.array_equal(mapped.keys, plain.keys)


def test_a_lenient_frames_mismatch_warns_the_same(monkeypatch: pytest.MonkeyPatch) -> None:
    path = BAD / "frames_mismatch.bvh"
    caught = []
    for limit in (0, 1 << 62):
        monkeypatch.setattr(_read, "MAP_BYTES", limit)
        with warnings.catch_warnings(record=True) as got:
            warnings.simplefilter("always")
            conversion.read(path, lenient=True)
        caught.append([(str(w.message), w.filename, w.lineno) for w in got])
    assert caught[0] == caught[1] and caught[0]


def test_the_map_is_closed_after_the_read(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    maps = []
    real = _read._file_data

    def spy(path: Path) -> object:
        data = real(path)
        maps.append(data)
        return data

    monkeypatch.setattr(_read, "MAP_BYTES", 0)
    monkeypatch.setattr(_read, "_file_data", spy)
    conversion.read(FIXTURES / "walk.bvh")
    with pytest.raises(FormatError):
        conversion.read(BAD / "non_numeric.bvh")
    assert len(maps) == 2 and all(m.closed for m in maps)


def test_an_empty_file_is_read_not_mapped(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(_read, "MAP_BYTES", 0)
    path = tmp_path / "empty.bvh"
    path.write_bytes(b"")
    assert _read._file_data(path) == b""
