"""Golden outputs: what the shared CMU clips convert to, as hashes, so a refactor can prove it changed no byte.

``python tests/golden/outputs.py --write`` records ``outputs.tsv`` beside this file;
``tests/test_golden_outputs.py`` converts the same clips again and compares. Re-record only
in a commit whose purpose is to change what conversions write, and say so in its message.

Each row: clip, settings name, output suffix, file (main or side file), sha256 of its bytes.
USD binary layers carry usd-core's own encoding, so a ``.usdc`` row also stores the hash of
the layer exported as text (``usda``), which is compared when usd-core's version differs
from the one that recorded the list.
"""

from __future__ import annotations

import csv
import hashlib
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # tests/realdata.py, also when run as a script
from realdata import SHARED, cmu_clips  # noqa: E402

LIST = HERE / "outputs.tsv"

#: The two settings of the acceptance: the defaults, and tolerance with fitted values and contacts.
SETTINGS: dict[str, dict[str, Any]] = {
    "default": {},
    "tol-fit-contacts": {"tolerance": "0.5%", "fit": "true", "contacts": "true"},
}
SUFFIXES = (".glb", ".usdc", ".bvh")


def usd_version() -> str:
    from pxr import Usd

    return ".".join(map(str, Usd.GetVersion()))


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _usda_text_hash(path: Path) -> str:
    from pxr import Sdf

    return _sha(Sdf.Layer.FindOrOpen(str(path)).ExportToString().encode())


def convert_case(clip: str, setting: str, suffix: str, out_dir: Path) -> Iterator[tuple[str, str, str]]:
    """Convert one case into ``out_dir``; yields (file role, sha256, text hash or '') per file written."""
    import mocapcompress as mc

    src = SHARED / clip
    dst = out_dir / (Path(clip).stem + suffix)
    conversion = mc.convert(src, dst, **SETTINGS[setting])
    for i, path in enumerate(conversion.outputs):
        role = "main" if i == 0 else path.name[len(dst.stem):]
        text = _usda_text_hash(path) if path.suffix == ".usdc" else ""
        yield role, _sha(path.read_bytes()), text


def cases() -> Iterator[tuple[str, str, str]]:
    for clip in cmu_clips():
        for setting in SETTINGS:
            for suffix in SUFFIXES:
                yield clip, setting, suffix


def write_list(out_dir: Path) -> int:
    rows = [("#usd-core", usd_version(), "", "", "", "")]
    for clip, setting, suffix in cases():
        for role, sha, text in convert_case(clip, setting, suffix, out_dir):
            rows.append((clip, setting, suffix, role, sha, text))
    with open(LIST, "w", newline="", encoding="utf-8") as fh:
        csv.writer(fh, delimiter="\t", lineterminator="\n").writerows(rows)
    return len(rows) - 1


def read_list() -> tuple[str, dict[tuple[str, str, str], list[tuple[str, str, str]]]]:
    """The recorded usd-core version and, per case, its files' (role, sha256, text hash)."""
    version, out = "", {}
    with open(LIST, newline="", encoding="utf-8") as fh:
        for row in csv.reader(fh, delimiter="\t"):
            if row[0] == "#usd-core":
                version = row[1]
                continue
            out.setdefault((row[0], row[1], row[2]), []).append((row[3], row[4], row[5]))
    return version, out


if __name__ == "__main__":
    import tempfile

    if sys.argv[1:] != ["--write"]:
        sys.exit("usage: python tests/golden/outputs.py --write")
    with tempfile.TemporaryDirectory() as tmp:
        n = write_list(Path(tmp))
    print(f"{LIST}: {n} files")
