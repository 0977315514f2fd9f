"""The shared real-data folder and the clips of it that tests select (imported by test modules)."""

from __future__ import annotations

import csv
from pathlib import Path

#: ``../shared/data`` beside the checkout; tests that read it are marked ``realdata``.
SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def cmu_clips(suffixes: tuple[str, ...] = (".bvh", ".amc")) -> list[str]:
    """Paths under ``SHARED`` of the CMU motion files (by MANIFEST.tsv's licence column), sorted.

    Empty when the folder is absent, so a module's parametrisation still collects.
    """
    manifest = SHARED / "MANIFEST.tsv"
    if not manifest.is_file():
        return []
    with open(manifest, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh, delimiter="\t"))
    return sorted(r["local_path"] for r in rows
                  if r["license_note"].startswith("CMU") and r["local_path"].endswith(suffixes))
