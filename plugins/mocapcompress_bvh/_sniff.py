"""Telling a BVH file by its first bytes, and its sidecar's name: stdlib only, so registering the
reader (and a read or convert without a sidecar) imports nothing more."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["sniff", "sidecar_path", "BOM"]

#: The UTF-8 byte order mark some exporters write before ``HIERARCHY``.
BOM = b"\xef\xbb\xbf"


def sniff(head: bytes) -> bool:
    """True when ``head`` starts with ``HIERARCHY`` (after a UTF-8 BOM and whitespace)."""
    h = head.lstrip()
    if h.startswith(BOM):
        h = h[len(BOM):].lstrip()
    return h[:9].upper() == b"HIERARCHY"


def sidecar_path(bvh: str | os.PathLike[str]) -> Path:
    """``walk.keys.json`` beside ``walk.bvh``; ``walk.v2.keys.json`` beside ``walk.v2``.

    Only a ``.bvh`` suffix is dropped, so a BVH written under another name never
    claims the sidecar of the ``walk.bvh`` next to it.
    """
    p = Path(bvh)
    base = p.stem if p.suffix.lower() == ".bvh" else p.name
    return p.with_name(base + ".keys.json")
