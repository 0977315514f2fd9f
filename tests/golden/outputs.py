"""Golden outputs: what the shared CMU clips convert to, as hashes, so a refactor can prove it changed no byte.

``python tests/golden/outputs.py --write`` records ``outputs.tsv`` beside this file;
``tests/test_golden_outputs.py`` converts the same clips again and compares. Re-record only
in a commit whose purpose is to change what conversions write, and say so in its message.

Each row: clip, settings name, output suffix, file (main or side file), sha256 of its bytes.
USD binary layers carry usd-core's own encoding, so a ``.usdc`` row also stores the hash of
the layer exported as text (``usda``), which is compared when usd-core's version differs
from the one that recorded the list. A main file's row also stores its **content**: the key
frames (sha256 of the int64 keys) and eight sums over the values read back (see
:func:`fingerprint`).

The bytes are exact only on the kind of CPU that recorded them: NumPy's AVX-512 builds of sin,
cos, exp and friends (SVML) round differently in the last bit from its AVX2/SSE ones, and that
bit reaches the 17-digit statistics in the files (185 of 223 files differed between the AVX-512
machine that recorded the list on 2026-12-15 and an AVX2 one). The list records the CPU class
(:func:`cpu_class`); on another class the test compares the content instead: the same key
frames and the same sums within 1e-6.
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


def cpu_class() -> str:
    """The NumPy version and the SIMD classes whose math functions round differently (x86-64 levels)."""
    import numpy as np
    from numpy._core._multiarray_umath import __cpu_features__ as features

    levels = [k for k in ("X86_V3", "X86_V4", "AVX512_SKX", "ASIMD", "SVE") if features.get(k)]
    return f"numpy {np.__version__}; " + (",".join(levels) or "baseline")


def fingerprint(path: Path) -> tuple[str, str]:
    """The content of an output as its reader gives it back: (sha256 of the key frames, eight sums).

    The sums are of the rotations (each quaternion with w >= 0) and translations: plain, weighted
    by key index and by joint index, and of squares; a value moved by more than about 1e-6 of a
    sum's size shows. They are written with 17 digits and compared with a relative 1e-6.
    """
    import numpy as np

    import mocapcompress as mc

    clip = mc.read(path)
    keys = np.asarray(getattr(clip, "keys", np.arange(clip.num_frames)), np.int64)
    q = np.where(clip.rotations[..., 3:] < 0, -clip.rotations, clip.rotations)
    t = clip.translations
    sums = []
    for v in (q, t):
        k = np.arange(v.shape[0])[:, None, None]
        j = np.arange(v.shape[1])[None, :, None]
        sums += [v.sum(), (v * (1 + k)).sum(), (v * (1 + j)).sum(), (v * v).sum()]
    return _sha(keys.tobytes()), ",".join(repr(float(x)) for x in sums)


def same_content(got: str, want: str, rtol: float = 1e-6) -> bool:
    """Whether two :func:`fingerprint` sums agree within ``rtol`` (of the larger, or absolutely near 0)."""
    a = [float(x) for x in got.split(",")]
    b = [float(x) for x in want.split(",")]
    return len(a) == len(b) and all(abs(x - y) <= rtol * max(abs(x), abs(y), 1.0) for x, y in zip(a, b, strict=True))


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _usda_text_hash(path: Path) -> str:
    from pxr import Sdf

    return _sha(Sdf.Layer.FindOrOpen(str(path)).ExportToString().encode())


def convert_case(clip: str, setting: str, suffix: str, out_dir: Path) -> Iterator[tuple[str, str, str, str, str]]:
    """Convert one case into ``out_dir``; yields per file written (file role, sha256, text hash or '',
    and for the main file its :func:`fingerprint`, else two '')."""
    import mocapcompress as mc

    src = SHARED / clip
    dst = out_dir / (Path(clip).stem + suffix)
    conversion = mc.convert(src, dst, **SETTINGS[setting])
    for i, path in enumerate(conversion.outputs):
        role = "main" if i == 0 else path.name[len(dst.stem):]
        text = _usda_text_hash(path) if path.suffix == ".usdc" else ""
        keys, sums = fingerprint(path) if i == 0 else ("", "")
        yield role, _sha(path.read_bytes()), text, keys, sums


def cases() -> Iterator[tuple[str, str, str]]:
    for clip in cmu_clips():
        for setting in SETTINGS:
            for suffix in SUFFIXES:
                yield clip, setting, suffix


def write_list(out_dir: Path) -> int:
    rows = [("#usd-core", usd_version(), "", "", "", "", "", ""), ("#cpu", cpu_class(), "", "", "", "", "", "")]
    for clip, setting, suffix in cases():
        for role, sha, text, keys, sums in convert_case(clip, setting, suffix, out_dir):
            rows.append((clip, setting, suffix, role, sha, text, keys, sums))
    with open(LIST, "w", newline="", encoding="utf-8") as fh:
        csv.writer(fh, delimiter="\t", lineterminator="\n").writerows(rows)
    return len(rows) - 1


def read_list() -> tuple[dict[str, str], dict[tuple[str, str, str], list[tuple[str, ...]]]]:
    """The recording's header (``usd-core``, ``cpu``) and, per case, its files' (role, sha256, text
    hash, key frames' sha256, sums)."""
    header: dict[str, str] = {}
    out: dict[tuple[str, str, str], list[tuple[str, ...]]] = {}
    with open(LIST, newline="", encoding="utf-8") as fh:
        for row in csv.reader(fh, delimiter="\t"):
            if row[0].startswith("#"):
                header[row[0][1:]] = row[1]
                continue
            out.setdefault((row[0], row[1], row[2]), []).append(tuple(row[3:8]))
    return header, out


if __name__ == "__main__":
    import tempfile

    if sys.argv[1:] != ["--write"]:
        sys.exit("usage: python tests/golden/outputs.py --write")
    with tempfile.TemporaryDirectory() as tmp:
        n = write_list(Path(tmp))
    print(f"{LIST}: {n} files")
