#!/usr/bin/env python3
"""Copy the pinned three.js files the viewer inlines, and three's LICENSE, into the package.

Run from the checkout after ``npm ci`` in tests/js (which pins three in tests/js/package.json)::

    python scripts/vendor_three.py

The files are copied byte for byte into ``mocapcompress/viewer/assets/three/``
(never edited by hand: ``mocapcompress.viewer.page`` rewrites the relative
imports when it inlines them), with ``MANIFEST.json`` naming the version and
each file's SHA-256 so a test can tell a stale or edited copy.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT / "tests" / "js" / "node_modules" / "three"
TARGET = ROOT / "mocapcompress" / "viewer" / "assets" / "three"
PINNED = "0.187.0"

#: Package-relative source path -> name in the package (flat: the page maps them by module name).
FILES = {
    "LICENSE": "LICENSE",
    "build/three.core.js": "three.core.js",
    "build/three.module.js": "three.module.js",
    "examples/jsm/loaders/GLTFLoader.js": "GLTFLoader.js",
    "examples/jsm/controls/OrbitControls.js": "OrbitControls.js",
    "examples/jsm/utils/BufferGeometryUtils.js": "BufferGeometryUtils.js",
    "examples/jsm/utils/SkeletonUtils.js": "SkeletonUtils.js",
}


def main() -> int:
    version = json.loads((SOURCE / "package.json").read_text(encoding="utf-8"))["version"]
    if version != PINNED:
        print(f"vendor_three: {SOURCE} holds three {version}, the viewer pins {PINNED}", file=sys.stderr)
        return 1
    TARGET.mkdir(parents=True, exist_ok=True)
    digests = {}
    for src, name in FILES.items():
        shutil.copyfile(SOURCE / src, TARGET / name)
        digests[name] = hashlib.sha256((TARGET / name).read_bytes()).hexdigest()
    manifest = {"package": "three", "version": version, "source": "tests/js/node_modules/three",
                "files": {name: {"from": src, "sha256": digests[name]} for src, name in FILES.items()}}
    (TARGET / "MANIFEST.json").write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
    print(f"vendor_three: copied three {version} ({len(FILES)} files) into {TARGET.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
