"""``host.discovery`` finds the entry points ``importlib.metadata`` finds, in its order, with the same metadata."""

from __future__ import annotations

import importlib
import subprocess
import sys
import warnings
from importlib import metadata
from importlib.machinery import PathFinder
from pathlib import Path
from typing import Any

import pytest

from mocapcompress.host import discovery

GROUP = "mocapcompress"


def _dist(name: str, version: str = "1.0", eps: str | bytes = "", meta: str | None = None) -> dict[str, str | bytes]:
    """The files of ``name-version.dist-info``: METADATA (``meta`` or Name and Version) and entry_points.txt."""
    info = f"{name}-{version}.dist-info"
    return {f"{info}/METADATA": f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n" if meta is None else meta,
            f"{info}/entry_points.txt": eps}


#: Layouts of a folder put first on sys.path, each with what it tests; "fast": read without importlib.metadata.
LAYOUTS: dict[str, tuple[dict[str, str | bytes], bool]] = {
    "one plugin, other groups and comments": (_dist("a", eps="[mocapcompress]\na = a_mod\n# no\n\n[other]\nx = y\n"),
                                              True),
    "two spellings of one name: the first listed wins": (
        {**_dist("Foo_Bar", eps="[mocapcompress]\nfb = one\n"),
         **_dist("foo.bar", "2.0", "[mocapcompress]\nfb2 = two\n")}, True),
    "attribute and extras, spaces around": (_dist("f", eps="[mocapcompress]\n  f=m:attr.x [extra]  \n"), True),
    "lines before any section, an empty section name": (_dist("r", eps="x = 1\n[mocapcompress]\nr = m\n[]\ny = 2\n"),
                                                        True),
    "carriage returns": (_dist("c", eps="[mocapcompress]\r\nc = m\r\n", meta="Name: c\r\nVersion: 1\r\n"), True),
    "a vertical tab splits a line": (_dist("w", eps="[mocapcompress]\nw = m\x0bx = m2\n"), True),
    "folded Name": (_dist("g", eps="[mocapcompress]\ng = m\n", meta="Name: g\n  more\nVersion: 1\n"), True),
    "no Version": (_dist("n", eps="[mocapcompress]\nn = m\n", meta="Name: n\n"), True),
    "lower-case keys, later duplicates": (_dist("l", eps="[mocapcompress]\nl = m\n",
                                                meta="name: l\nversion:   1 \nName: second\n"), True),
    "a header name with a blank": (_dist("s", eps="[mocapcompress]\ns = m\n", meta="Name : s\nVersion: 1\n"), True),
    "a continuation line first": (_dist("k", eps="[mocapcompress]\nk = m\n", meta=" x\nName: k\nVersion: 1\n"), True),
    "a From line": (_dist("o", eps="[mocapcompress]\no = m\n", meta="From x\nName: o\nVersion: 1\n"), True),
    "empty METADATA, PKG-INFO": ({"e-1.dist-info/METADATA": "", "e-1.dist-info/PKG-INFO": "Name: e\nVersion: 9\n",
                                  "e-1.dist-info/entry_points.txt": "[mocapcompress]\ne = m\n"}, True),
    "no METADATA": ({"z-1.dist-info/entry_points.txt": "[mocapcompress]\nz = m\n"}, True),
    "egg-info folder": ({"p-1.egg-info/PKG-INFO": "Name: p\nVersion: 3\n",
                         "p-1.egg-info/entry_points.txt": "[mocapcompress]\np = m\n"}, True),
    "egg-info file": ({"q-1.egg-info": "Name: q\nVersion: 1\n"}, True),
    "no version in the folder name": ({"nd.dist-info/METADATA": "Name: nd\nVersion: 1\n",
                                       "nd.dist-info/entry_points.txt": "[mocapcompress]\nnd = m\n"}, True),
    "an upper-case suffix": ({"U-1.DIST-INFO/METADATA": "Name: U\nVersion: 1\n",
                              "U-1.DIST-INFO/entry_points.txt": "[mocapcompress]\nu = m\n"}, False),
    "a name of dots only": ({"..dist-info/METADATA": "Name: d\nVersion: 1\n",
                             "..dist-info/entry_points.txt": "[mocapcompress]\nd = m\n"}, False),
    "a line without '=' in another group": (_dist("b", eps="[other]\nbroken line\n"), False),
    "entry_points.txt not UTF-8": (_dist("u8", eps=b"[mocapcompress]\nb = \xff\n"), False),
}


def _only_the_standard_finder() -> bool:
    """Whether distributions are found by the standard path finder alone (``importlib_metadata``, the
    backport, once imported, adds its own finder, and discovery hands the lookup to importlib)."""
    return not any(f is not PathFinder and getattr(f, "find_distributions", None) for f in sys.meta_path)


def _layout(site: Path, files: dict[str, str | bytes]) -> None:
    for rel, content in files.items():
        path = site / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content, newline="")


def _described(find: Any) -> tuple[Any, list[str]]:
    """``(name, value, group, folder, Name, Version)`` of each entry point, or the error; and the warnings."""
    importlib.invalidate_caches()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            found: Any = []
            for ep in find():
                dist = ep.dist
                folder = str(dist.path if isinstance(dist, discovery._Distribution) else dist._path)
                found.append((ep.name, ep.value, ep.group, folder, dist.metadata["Name"], dist.metadata["Version"]))
        except Exception as exc:  # noqa: BLE001 - the same error is part of the same behaviour
            found = f"{type(exc).__name__}: {exc}"
    return found, [str(w.message) for w in caught]


@pytest.mark.parametrize("label", list(LAYOUTS))
def test_discovery_matches_importlib_metadata(label: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    files, fast = LAYOUTS[label]
    site = tmp_path / "site"
    site.mkdir()
    _layout(site, files)
    monkeypatch.syspath_prepend(str(site))
    expected = _described(lambda: metadata.entry_points(group=GROUP))
    assert _described(lambda: discovery.entry_points(GROUP)) == expected
    if fast and _only_the_standard_finder():  # read without importlib.metadata
        assert isinstance(discovery._scan(GROUP), list)
    elif not fast:  # handed to it
        with pytest.raises(discovery._Unusual):
            discovery._scan(GROUP)


def test_a_distribution_earlier_on_the_path_shadows_a_later_one(tmp_path: Path,
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    for folder, target in (("late", "late_mod"), ("early", "early_mod")):
        site = tmp_path / folder
        _layout(site, _dist("same", eps=f"[mocapcompress]\nsame = {target}\n"))
        monkeypatch.syspath_prepend(str(site))
    assert [ep.value for ep in discovery.entry_points(GROUP) if ep.name == "same"] == ["early_mod"]
    assert _described(lambda: discovery.entry_points(GROUP)) == _described(lambda: metadata.entry_points(group=GROUP))


def test_the_installed_environment_is_read_without_importlib_metadata() -> None:
    # In a fresh process: an earlier test of the suite may have imported the importlib_metadata backport,
    # whose finder would hand the lookup over (that case has its own test below).
    code = ("from importlib import metadata\nfrom mocapcompress.host import discovery\n"
            f"got = [(e.name, e.value) for e in discovery._scan({GROUP!r})]\n"
            f"assert got and got == [(e.name, e.value) for e in metadata.entry_points(group={GROUP!r})], got\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr


def test_a_zip_on_the_path_or_a_finder_of_distributions_goes_to_importlib(tmp_path: Path,
                                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    archive = tmp_path / "plugins.zip"
    archive.write_bytes(b"PK\x05\x06" + b"\0" * 18)  # an empty zip archive
    monkeypatch.syspath_prepend(str(archive))
    with pytest.raises(discovery._Unusual):
        discovery._scan(GROUP)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p != str(archive)])

    class Finder:
        @staticmethod
        def find_distributions(context: Any = None) -> list[Any]:
            return []

    monkeypatch.setattr(sys, "meta_path", [*sys.meta_path, Finder])
    with pytest.raises(discovery._Unusual):
        discovery._scan(GROUP)
    assert [ep.name for ep in discovery.entry_points(GROUP)] == [ep.name for ep in metadata.entry_points(group=GROUP)]


@pytest.mark.parametrize("value", ["not valid!", "no_such_module_xyz", "os:path.join", "os.path:nope"])
def test_loading_gives_what_importlib_gives(value: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _layout(tmp_path, _dist("ld", eps=f"[mocapcompress]\nld = {value}\n"))
    monkeypatch.syspath_prepend(str(tmp_path))

    def loaded(eps: Any) -> str:
        ep = next(e for e in eps if e.name == "ld")
        try:
            return repr(ep.load())
        except Exception as exc:  # noqa: BLE001 - compared, error for error
            return f"{type(exc).__name__}: {exc}"

    assert loaded(discovery.entry_points(GROUP)) == loaded(metadata.entry_points(group=GROUP))


def test_the_importlib_metadata_backport_takes_over_and_the_result_stays_the_same() -> None:
    # importlib_metadata, once imported, puts its own finder on sys.meta_path (and takes the stdlib
    # PathFinder's find_distributions away): discovery then leaves the lookup to importlib.metadata.
    pytest.importorskip("importlib_metadata")
    code = ("import importlib_metadata, sys\nfrom importlib import metadata\nfrom mocapcompress.host import discovery\n"
            "got = [(e.name, e.value) for e in discovery.entry_points('mocapcompress')]\n"
            "assert got == [(e.name, e.value) for e in metadata.entry_points(group='mocapcompress')], got\n"
            "assert got and not isinstance(discovery.entry_points('mocapcompress'), list)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
