"""Telling a BVH file by its first bytes: stdlib only, so registering the reader imports nothing heavy."""

from __future__ import annotations

__all__ = ["sniff", "BOM"]

#: The UTF-8 byte order mark some exporters write before ``HIERARCHY``.
BOM = b"\xef\xbb\xbf"


def sniff(head: bytes) -> bool:
    """True when ``head`` starts with ``HIERARCHY`` (after a UTF-8 BOM and whitespace)."""
    h = head.lstrip()
    if h.startswith(BOM):
        h = h[len(BOM):].lstrip()
    return h[:9].upper() == b"HIERARCHY"
