"""Loading a glTF 2.0 asset: the GLB container or JSON text, its buffers, its accessors.

Everything wrong with the file is a :class:`~mocapcompress.errors.FormatError`
naming the file and, for JSON syntax errors, the line and column; for bad
references it names the JSON pointer (``accessors[3]``).
"""

from __future__ import annotations

import base64
import binascii
import functools
import hashlib
import importlib
import json
import os
import re
import stat
import struct
import sys
from pathlib import Path
from typing import Any, cast
from urllib.parse import unquote

import numpy as np
from numpy.typing import NDArray

from mocapcompress.errors import FormatError, MissingDependencyError, UnsupportedFeatureError

__all__ = ["Asset", "load", "buffer_files", "digest_of", "BIN_DIGEST", "read_regular"]

_GLB_MAGIC = b"glTF"
_CHUNK_JSON, _CHUNK_BIN = 0x4E4F534A, 0x004E4942
_DTYPES = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
_BUFFER_EXTENSIONS = {"EXT_meshopt_compression", "KHR_meshopt_compression"}
_MESHOPT = "EXT_meshopt_compression"
_MAX_DECODED = 1 << 31  # bytes one compressed buffer view may decode to
_MAX_IMPLICIT = 1 << 24  # elements of an accessor that has no bufferView (the spec's zero-filled accessor)
#: ``buffers[i].extras`` key of the SHA-256 (hex) of the buffer file this writer wrote beside its .gltf: the
#: .gltf is renamed into place after its .bin, so a kill between the renames leaves a pair the reader refuses.
BIN_DIGEST = "mocapcompress:sha256"
_NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}


#: Deepest nesting of arrays and objects read (real glTF files nest about 6 deep; extras a little more).
MAX_DEPTH = 100
_JSON_TOKEN = re.compile(r'"(?:[^"\\]|\\.)*"?|[\[\]{}]|-?\d+')


def _position(text: str, offset: int) -> tuple[int, int]:
    """1-based line and column of character ``offset`` of ``text``."""
    return text.count("\n", 0, offset) + 1, offset - (text.rfind("\n", 0, offset) + 1) + 1


def _too_deep(text: str) -> int | None:
    """Offset of the first bracket nested deeper than MAX_DEPTH, outside strings (None: there is none)."""
    depth = 0
    for m in _JSON_TOKEN.finditer(text):
        c = m.group()[0]
        if c in "[{":
            depth += 1
            if depth > MAX_DEPTH:
                return m.start()
        elif c in "]}":
            depth -= 1
    return None


def _huge_int(text: str, digits: int) -> int | None:
    """Offset of the first integer literal (outside strings) of more than ``digits`` digits."""
    for m in _JSON_TOKEN.finditer(text):
        if m.group()[0] != '"' and len(m.group().lstrip("-")) > digits:
            return m.start()
    return None


def _doc_depth_ok(doc: Any) -> bool:
    """Whether no array or object of the parsed ``doc`` is nested deeper than MAX_DEPTH (no recursion)."""
    stack: list[tuple[Any, int]] = [(doc, 1)]
    while stack:
        value, depth = stack.pop()
        if depth > MAX_DEPTH:
            return False
        items = value.values() if isinstance(value, dict) else value
        stack.extend((v, depth + 1) for v in items if isinstance(v, (dict, list)))
    return True


def _parse_json(text: bytes, path: Path, where: str) -> dict[str, Any]:
    try:
        decoded = text.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        # Line and column of the bad byte count in the JSON text (the file itself for .gltf).
        line = text.count(b"\n", 0, exc.start) + 1
        column = exc.start - (text.rfind(b"\n", 0, exc.start) + 1) + 1
        raise FormatError(f"{where} is not UTF-8 text (byte {exc.start})", path, line, column) from None
    deep = f"{where}: arrays and objects nested more than {MAX_DEPTH} deep"
    try:
        doc = json.loads(decoded)
    except json.JSONDecodeError as exc:
        raise FormatError(f"{where}: invalid JSON: {exc.msg}", path, exc.lineno, exc.colno) from None
    except RecursionError:
        at = _too_deep(decoded)
        raise FormatError(deep, path, *(_position(decoded, at) if at is not None else ())) from None
    except ValueError as exc:  # an integer past int()'s digit limit (sys.set_int_max_str_digits)
        limit = sys.get_int_max_str_digits() if hasattr(sys, "get_int_max_str_digits") else 0
        at = _huge_int(decoded, limit) if limit else None
        message = f"{where}: an integer of more than {limit} digits" if at is not None else f"{where}: {exc}"
        raise FormatError(message, path, *(_position(decoded, at) if at is not None else ())) from None
    if not isinstance(doc, dict):
        raise FormatError(f"{where}: the top level must be a JSON object", path, 1, 1)
    if not _doc_depth_ok(doc):  # parsed, but too deep for the checks and pygltflib, which recurse
        at = _too_deep(decoded)
        raise FormatError(deep, path, *(_position(decoded, at) if at is not None else ())) from None
    return doc


_I, _N, _S, _B, _L, _O = "index", "number", "string", "boolean", "array", "object"
#: The properties the reader uses, per top-level array: name -> (kind, required). Checked on the raw
#: JSON so a wrong type becomes a message naming its JSON pointer, not an error deep in the reader.
_FIELDS: dict[str, dict[str, tuple[str, bool]]] = {
    "accessors": {"componentType": (_I, True), "count": (_I, True), "type": (_S, True), "bufferView": (_I, False),
                  "byteOffset": (_I, False), "normalized": (_B, False), "sparse": (_O, False)},
    "bufferViews": {"buffer": (_I, True), "byteLength": (_I, True), "byteOffset": (_I, False),
                    "byteStride": (_I, False)},
    "buffers": {"byteLength": (_I, True), "uri": (_S, False)},
    "nodes": {"children": (_L, False), "matrix": (_L, False), "translation": (_L, False), "rotation": (_L, False),
              "scale": (_L, False), "name": (_S, False)},
    "skins": {"joints": (_L, True), "name": (_S, False)},
    "animations": {"channels": (_L, True), "samplers": (_L, True), "name": (_S, False)},
}
_NESTED: dict[str, dict[str, tuple[str, bool]]] = {
    "channels": {"sampler": (_I, True), "target": (_O, True)},
    "target": {"node": (_I, False), "path": (_S, True)},
    "samplers": {"input": (_I, True), "output": (_I, True), "interpolation": (_S, False)},
    "sparse": {"count": (_I, True), "indices": (_O, True), "values": (_O, True)},
    "indices": {"bufferView": (_I, True), "byteOffset": (_I, False), "componentType": (_I, True)},
    "values": {"bufferView": (_I, True), "byteOffset": (_I, False)},
}
#: Longest vector a node property may hold.
_LENGTHS = {"matrix": 16, "translation": 3, "rotation": 4, "scale": 3}


def _kind_ok(value: Any, kind: str) -> bool:
    if kind == _I:
        return isinstance(value, int) and not isinstance(value, bool) and value >= 0
    if kind == _N:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    return isinstance(value, {_S: str, _B: bool, _L: list, _O: dict}[kind])


def _check_object(obj: Any, fields: dict[str, tuple[str, bool]], where: str, path: Path) -> None:
    if not isinstance(obj, dict):
        raise FormatError(f"{where} must be a JSON object, got {type(obj).__name__}", path)
    for name, (kind, required) in fields.items():
        if name not in obj:
            if required:
                raise FormatError(f"{where} has no {name!r}", path)
            continue
        value = obj[name]
        if not _kind_ok(value, kind):
            what = "an index (integer >= 0)" if kind == _I else f"a JSON {kind}"
            raise FormatError(f"{where}.{name} must be {what}, got {json.dumps(value)[:40]}", path)
        if name in _NESTED and kind == _O:
            _check_object(value, _NESTED[name], f"{where}.{name}", path)
        elif name in _NESTED:
            for i, item in enumerate(value):
                _check_object(item, _NESTED[name], f"{where}.{name}[{i}]", path)
        elif name in ("children", "joints") and not all(_kind_ok(v, _I) for v in value):
            raise FormatError(f"{where}.{name} must list node indices (integers >= 0)", path)
        elif name in _LENGTHS and (len(value) != _LENGTHS[name] or not all(_kind_ok(v, _N) for v in value)):
            raise FormatError(f"{where}.{name} must be {_LENGTHS[name]} numbers", path)


def _check_structure(doc: dict[str, Any], path: Path) -> None:
    """Raise a FormatError naming the JSON pointer of the first property of the wrong type."""
    for key in ("asset", "extras"):
        if key in doc and not isinstance(doc[key], dict):
            raise FormatError(f"{key} must be a JSON object", path)
    required = doc.get("extensionsRequired", [])
    if not isinstance(required, list) or not all(isinstance(e, str) for e in required):
        raise FormatError("extensionsRequired must be a JSON array of names", path)
    for top, fields in _FIELDS.items():
        items = doc.get(top, [])
        if not isinstance(items, list):
            raise FormatError(f"{top} must be a JSON array", path)
        for i, obj in enumerate(items):
            _check_object(obj, fields, f"{top}[{i}]", path)


def _split_glb(raw: bytes, path: Path) -> tuple[dict[str, Any], bytes | None]:
    if len(raw) < 20:
        raise FormatError(f"GLB file truncated: {len(raw)} bytes, a header and a JSON chunk need at least 20", path)
    _, version, length = struct.unpack_from("<4sII", raw, 0)
    if version != 2:
        raise UnsupportedFeatureError(f"GLB version {version}; only glTF 2.0 (GLB version 2) is read", path)
    if length > len(raw):
        raise FormatError(f"GLB file truncated: the header says {length} bytes, the file has {len(raw)}", path)
    offset, doc, bin_chunk = 12, None, None
    while offset + 8 <= length:
        size, kind = struct.unpack_from("<II", raw, offset)
        start, end = offset + 8, offset + 8 + size
        if end > length:
            raise FormatError(f"GLB chunk at byte {offset} runs past the end of the file ({end} > {length})", path)
        if doc is None:
            if kind != _CHUNK_JSON:
                raise FormatError(f"GLB: the first chunk must be JSON, got type 0x{kind:08x}", path)
            doc = _parse_json(raw[start:end], path, "GLB JSON chunk")
        elif kind == _CHUNK_BIN and bin_chunk is None:
            bin_chunk = raw[start:end]
        offset = end + (-end % 4)
    if doc is None:
        raise FormatError("GLB file has no JSON chunk", path)
    return doc, bin_chunk


class Asset:
    """A loaded glTF document: the typed ``gltf`` (pygltflib), its raw JSON ``doc``, resolved buffers."""

    def __init__(self, path: Path, doc: dict[str, Any], gltf: Any, buffers: list[bytes]) -> None:
        self.path = path
        self.doc = doc
        self.gltf = gltf
        self.buffers = buffers
        #: EXT_meshopt_compression views, decoded: their data instead of their buffer's bytes.
        self.decoded: dict[int, bytes] = {}
        #: SHA-256 (hex) of the file's bytes and of every buffer file it names, in order: what the writer
        #: checks before it rewrites this asset (:func:`digest_of`).
        self.digest = ""

    def error(self, message: str) -> FormatError:
        return FormatError(message, self.path)

    def accessor(self, index: int, what: str) -> NDArray[np.float64]:
        """Accessor ``index`` as float64, shape (count, components); normalized integers mapped to [0, 1] / [-1, 1]."""
        accs = self.gltf.accessors or []
        if not isinstance(index, int) or not 0 <= index < len(accs):
            raise self.error(f"{what} refers to accessor {index}, but there are {len(accs)}")
        acc = accs[index]
        where = f"accessors[{index}] ({what})"
        if acc.componentType not in _DTYPES or acc.type not in _NCOMP:
            raise self.error(f"{where}: unknown componentType {acc.componentType} or type {acc.type!r}")
        dtype = np.dtype(_DTYPES[acc.componentType]).newbyteorder("<")
        ncomp = _NCOMP[acc.type]
        if acc.type.startswith("MAT") and dtype.itemsize < 4:
            raise UnsupportedFeatureError(f"{where}: byte/short matrices (column padding) are not read", self.path)
        count = int(acc.count or 0)
        if acc.bufferView is None:
            if count > _MAX_IMPLICIT:  # all zeros: no data backs the count, so bound the allocation
                raise self.error(f"{where}: count {count} without a bufferView (at most {_MAX_IMPLICIT} are read)")
            out = np.zeros((count, ncomp), dtype)
        else:
            out = self._view_elements(acc.bufferView, int(acc.byteOffset or 0), dtype, ncomp, count, where)
        if acc.sparse is not None:
            out = self._apply_sparse(acc.sparse, out, dtype, ncomp, where)
        result = out.astype(np.float64)
        if acc.normalized and dtype.kind in "iu":
            info = np.iinfo(cast("np.dtype[np.integer[Any]]", dtype))  # the kind check is the narrowing
            result = np.maximum(result / info.max, -1.0)
        return result

    def _view_elements(self, view_index: int, offset: int, dtype: np.dtype, ncomp: int, count: int,
                       where: str) -> NDArray[Any]:
        views = self.gltf.bufferViews or []
        if not 0 <= view_index < len(views):
            raise self.error(f"{where} refers to bufferView {view_index}, but there are {len(views)}")
        view = views[view_index]
        if view_index in self.decoded:
            data, v_off, v_len = self.decoded[view_index], 0, len(self.decoded[view_index])
        elif not 0 <= view.buffer < len(self.buffers):
            raise self.error(
                f"bufferViews[{view_index}] refers to buffer {view.buffer}, but there are {len(self.buffers)}"
            )
        else:
            data = self.buffers[view.buffer]
            v_off, v_len = int(view.byteOffset or 0), int(view.byteLength)
        if v_off + v_len > len(data):
            raise self.error(
                f"bufferViews[{view_index}] spans bytes {v_off}..{v_off + v_len} of buffer {view.buffer}, "
                f"which holds {len(data)} bytes"
            )
        elem = dtype.itemsize * ncomp
        stride = int(view.byteStride or elem)
        if count and offset + stride * (count - 1) + elem > v_len:
            raise self.error(f"{where}: {count} elements from byte {offset} run past bufferViews[{view_index}] "
                             f"({v_len} bytes)")
        if count == 0:
            return np.zeros((0, ncomp), dtype)
        base = np.frombuffer(data, np.uint8, count=v_len, offset=v_off)
        arr = np.lib.stride_tricks.as_strided(
            base[offset:].view(np.uint8), shape=(count, elem), strides=(stride, 1), writeable=False
        )
        return np.ascontiguousarray(arr).view(dtype).reshape(count, ncomp)

    def _apply_sparse(self, sparse: Any, out: NDArray[Any], dtype: np.dtype, ncomp: int, where: str) -> NDArray[Any]:
        n = int(sparse.count)
        itype = np.dtype(_DTYPES.get(sparse.indices.componentType, np.uint8)).newbyteorder("<")
        idx = self._view_elements(sparse.indices.bufferView, int(sparse.indices.byteOffset or 0), itype, 1, n,
                                  f"{where} sparse indices")[:, 0].astype(np.int64)
        vals = self._view_elements(sparse.values.bufferView, int(sparse.values.byteOffset or 0), dtype, ncomp, n,
                                   f"{where} sparse values")
        if idx.size and (idx.min() < 0 or idx.max() >= len(out)):
            raise self.error(f"{where}: sparse index {int(idx.max())} is out of range 0..{len(out) - 1}")
        out = out.copy()
        out[idx] = vals
        return out


_SCHEME = re.compile(r"[A-Za-z][A-Za-z0-9+.-]*:")
_BASE64 = re.compile(r"[A-Za-z0-9+/]*={0,2}")
_CHUNK = 1 << 24  # bytes read at a time from a buffer file (a huge byteLength allocates nothing up front)


def _show(uri: str) -> str:
    """``uri`` quoted for a one-line message: escaped, and cut after 80 characters."""
    return repr(uri[:80]) + ("..." if len(uri) > 80 else "")


def _kind(mode: int) -> str:
    return ("a FIFO" if stat.S_ISFIFO(mode) else "a folder" if stat.S_ISDIR(mode)
            else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode)
            else "a socket" if stat.S_ISSOCK(mode) else "not a regular file")


def _data_uri(uri: str, need: int, where: str, path: Path) -> bytes:
    """The bytes of a base64 ``data:`` URI, refused unless it decodes to ``need`` bytes (up to 3 of padding)."""
    head, sep, payload = uri.partition(",")
    if not sep or not head.endswith(";base64"):
        raise FormatError(f"{where}: data URI is not base64 ('{head[:40]}')", path)
    if len(payload) % 4 == 0 and _BASE64.fullmatch(payload) is not None:
        size = len(payload) // 4 * 3 - (len(payload) - len(payload.rstrip("=")))  # known before decoding
    else:
        size = -1  # not plain base64: binascii says what is wrong (or decodes an odd but valid text)
    if 0 <= size < need:
        raise FormatError(f"{where} is truncated: byteLength {need}, but {size} bytes are there", path)
    if size > need + 3:
        raise FormatError(f"{where}: the data URI holds {size} bytes, but byteLength is {need}", path)
    try:
        data = base64.b64decode(payload, validate=True)
    except (binascii.Error, ValueError) as exc:
        raise FormatError(f"{where}: broken base64 data URI ({exc})", path) from None
    if len(data) > need + 3:
        raise FormatError(f"{where}: the data URI holds {len(data)} bytes, but byteLength is {need}", path)
    return data


def _buffer_file(uri: str, need: int, where: str, path: Path, allow_external: bool) -> bytes:
    """At most ``need`` bytes of the file a buffer ``uri`` names, if the read may open it.

    Only a regular file (checked with ``os.stat`` before opening: never a FIFO, device, socket or
    folder) inside the model's folder (real paths, so links are followed first) or, with
    ``allow_external``, anywhere.
    """
    if _SCHEME.match(uri):
        raise FormatError(f"{where}: refusing the uri {_show(uri)}: only a relative path to a file in the model's "
                          "folder or a data: URI is read", path)
    name = unquote(uri)
    side = path.parent / name
    try:
        st = os.stat(side)
    except ValueError:  # a NUL byte
        raise FormatError(f"{where}: refusing the uri {_show(uri)}: not a file name", path) from None
    except OSError as exc:
        raise FormatError(f"{where}: cannot read {_show(uri)} ({exc.strerror or exc})", path) from None
    if not stat.S_ISREG(st.st_mode):
        raise FormatError(f"{where}: refusing the uri {_show(uri)}: {side} is {_kind(st.st_mode)}, not a regular "
                          "file", path)
    real = Path(os.path.realpath(side))
    folder = Path(os.path.realpath(path.parent))
    if not allow_external and folder not in real.parents:
        raise FormatError(f"{where}: refusing the uri {_show(uri)}: {real} is outside the model's folder {folder} "
                          "(reader option allow_external=true reads it)", path)
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(real, flags)  # O_NONBLOCK: a FIFO swapped in after the stat does not block the open
    except OSError as exc:
        raise FormatError(f"{where}: cannot read {_show(uri)} ({exc.strerror or exc})", path) from None
    try:
        opened = os.fstat(fd)
        if not stat.S_ISREG(opened.st_mode) or (opened.st_dev, opened.st_ino) != (st.st_dev, st.st_ino):
            raise FormatError(f"{where}: refusing the uri {_show(uri)}: {real} changed while it was opened", path)
        chunks: list[bytes] = []
        left = need
        while left > 0:
            chunk = os.read(fd, min(left, _CHUNK))
            if not chunk:
                break
            chunks.append(chunk)
            left -= len(chunk)
    except OSError as exc:
        raise FormatError(f"{where}: cannot read {_show(uri)} ({exc.strerror or exc})", path) from None
    finally:
        os.close(fd)
    return b"".join(chunks)


def _resolve_buffers(doc: dict[str, Any], bin_chunk: bytes | None, path: Path,
                     allow_external: bool = False) -> list[bytes]:
    out: list[bytes] = []
    for i, buf in enumerate(doc.get("buffers", [])):
        uri = buf.get("uri")
        need = int(buf.get("byteLength", 0))
        where = f"buffers[{i}]"
        if uri is None and ((buf.get("extensions") or {}).get(_MESHOPT) or {}).get("fallback") is True:
            out.append(b"")  # no data: only compressed views (decoded on load) point into it
            continue
        if uri is None:
            if i != 0 or bin_chunk is None:
                raise FormatError(f"buffers[{i}] has no uri and there is no GLB binary chunk for it", path)
            data = bin_chunk
        elif uri[:5].lower() == "data:":
            data = _data_uri(uri, need, where, path)
        else:
            data = _buffer_file(uri, need, where, path, allow_external)
        torn = _torn_pair(buf, data, uri, where, path) if uri is not None and uri[:5].lower() != "data:" else None
        if len(data) < need:
            also = f" ({torn}" + ")" if torn else ""
            raise FormatError(f"buffers[{i}] is truncated: byteLength {need}, but {len(data)} bytes are there{also}",
                              path)
        if torn:
            raise FormatError(f"{where}: {torn}", path)
        out.append(data)
    return out


def _torn_pair(buf: dict[str, Any], data: bytes, uri: str, where: str, path: Path) -> str | None:
    """Why the buffer file is not the one this tool wrote with ``path`` (its recorded SHA-256 differs), or None.

    Only files this writer wrote carry the record (``buffers[i].extras``); other producers' files have
    none and are read as they are.
    """
    extras = buf.get("extras")
    recorded = extras.get(BIN_DIGEST) if isinstance(extras, dict) else None
    if recorded is None:
        return None
    if not isinstance(recorded, str):
        raise FormatError(f"{where}.extras[{BIN_DIGEST!r}] must be a hex string, got {json.dumps(recorded)[:40]}",
                          path)
    if hashlib.sha256(data).hexdigest() == recorded.lower():
        return None
    return (f"{path.parent / unquote(uri)} is not the buffer file written with this .gltf (its SHA-256 differs "
            f"from the one {path.name} records): an interrupted write or an edited file; write the pair again")


def digest_of(raw: bytes, doc: dict[str, Any], buffers: list[bytes]) -> str:
    """SHA-256 (hex) of a glTF file's bytes ``raw`` and of the buffers its ``doc`` reads from files."""
    h = hashlib.sha256(raw)
    for buf, data in zip(doc.get("buffers", []), buffers, strict=False):
        uri = buf.get("uri")
        if isinstance(uri, str) and uri[:5].lower() != "data:":
            h.update(data)
    return h.hexdigest()


def buffer_files(path: Path) -> list[Path]:
    """The files the buffers of the glTF ``path`` name (not data URIs): the reader's side files.

    Cheap and never raising (a file that cannot be parsed names none); it opens only ``path``,
    and only if it is a regular file.
    """
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            return []
        with open(path, "rb") as f:
            raw = f.read()
        if raw[:4] == _GLB_MAGIC:
            (jlen,) = struct.unpack_from("<I", raw, 12)
            raw = raw[20:20 + jlen]
        doc = json.loads(raw.decode("utf-8-sig"))
        out = []
        for buf in doc.get("buffers", []):
            uri = buf.get("uri") if isinstance(buf, dict) else None
            if isinstance(uri, str) and uri and not _SCHEME.match(uri) and "\0" not in uri:
                out.append(path.parent / unquote(uri))
        return out
    except Exception:  # noqa: BLE001 - side_files must never raise: the read itself reports the problem
        return []


def read_regular(path: Path) -> bytes:
    """The bytes of ``path``, refused unless it is a regular file when opened (never blocks on a FIFO).

    The glTF writer re-reads a clip's source file at write time; the file may have been swapped for a
    FIFO or device since it was read, so the type is checked on the open descriptor.
    """
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        raise FormatError(f"cannot read the file ({exc.strerror or exc})", path) from None
    except ValueError:  # a NUL byte in the name
        raise FormatError("not a file name", path) from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise FormatError(f"refusing to read {_kind(st.st_mode)}: only regular files are read", path)
        chunks: list[bytes] = []
        while True:
            chunk = os.read(fd, _CHUNK)
            if not chunk:
                break
            chunks.append(chunk)
    except OSError as exc:
        raise FormatError(f"cannot read the file ({exc.strerror or exc})", path) from None
    finally:
        os.close(fd)
    return b"".join(chunks)


@functools.lru_cache(maxsize=4)
def _typed(text: str) -> Any:
    """pygltflib's document for the JSON ``text``, parsed once per text.

    A conversion loads one file several times (its animation list, each animation, the writer
    checking the source), and pygltflib's decoder is the slow part (0.3 s for Fox.glb). Nothing
    mutates the typed document, so equal texts can share it.
    """
    import pygltflib

    return pygltflib.GLTF2.from_json(text)


def load(path: Path, allow_external: bool = False) -> Asset:
    """Parse ``path`` (.glb or .gltf) into an :class:`Asset` with every buffer loaded.

    Buffer files are read only inside the model's folder unless ``allow_external``; see
    :func:`_buffer_file`.
    """
    try:
        import pygltflib  # noqa: F401 - the dependency check, before any work
    except ImportError:  # pragma: no cover - depends on the environment
        raise MissingDependencyError("pygltflib", "gltf", "glTF input") from None
    raw = read_regular(path)
    if raw[:4] == _GLB_MAGIC:
        doc, bin_chunk = _split_glb(raw, path)
    else:
        doc, bin_chunk = _parse_json(raw, path, "glTF JSON"), None
    _check_structure(doc, path)
    version = str(doc.get("asset", {}).get("version", ""))
    if not version.startswith("2."):
        raise UnsupportedFeatureError(f"asset.version is {version or 'missing'!r}; only glTF 2.0 is read", path)
    # Extensions that change how buffer views are stored would make every accessor read garbage.
    # EXT_meshopt_compression is decoded (meshopt); the others are refused when required.
    packed = sorted((set(doc.get("extensionsRequired", [])) & _BUFFER_EXTENSIONS) - {_MESHOPT})
    if packed:
        raise UnsupportedFeatureError(f"required extension {', '.join(packed)} (compressed buffer views) is not read",
                                      path)
    try:
        gltf = _typed(json.dumps(doc))
    except Exception as exc:  # pygltflib's decoder raises assorted types on malformed objects
        raise FormatError(f"malformed glTF document ({type(exc).__name__}: {exc})", path) from None
    buffers = _resolve_buffers(doc, bin_chunk, path, allow_external)
    asset = Asset(path, doc, gltf, buffers)
    asset.digest = digest_of(raw, doc, buffers)
    if _MESHOPT in doc.get("extensionsUsed", []):
        asset.decoded = _decode_meshopt(doc, buffers, path, _MESHOPT in doc.get("extensionsRequired", []))
    return asset


_MODES = ("ATTRIBUTES", "TRIANGLES", "INDICES")
_FILTERS = ("NONE", "OCTAHEDRAL", "QUATERNION", "EXPONENTIAL")


def _decode_meshopt(doc: dict[str, Any], buffers: list[bytes], path: Path, required: bool) -> dict[int, bytes]:
    """The data of every ``EXT_meshopt_compression`` buffer view, decoded (meshopt's decoder), by view index.

    Without the meshopt package a file that only *uses* the extension reads its fallback data;
    one that requires it raises MissingDependencyError.
    """
    try:
        # no type information in the package: imported by name, used as Any
        meshopt: Any = importlib.import_module("meshopt")
    except ImportError:  # pragma: no cover - depends on the environment
        if required:
            raise MissingDependencyError("meshopt", "gltf", "EXT_meshopt_compression input") from None
        return {}
    out: dict[int, bytes] = {}
    for i, view in enumerate(doc.get("bufferViews", [])):
        ext = (view.get("extensions") or {}).get(_MESHOPT)
        if ext is None:
            continue
        where = f"bufferViews[{i}].extensions.{_MESHOPT}"
        if not isinstance(ext, dict):
            raise FormatError(f"{where} must be a JSON object", path)
        _check_object(ext, {"buffer": (_I, True), "byteOffset": (_I, False), "byteLength": (_I, True),
                            "byteStride": (_I, True), "count": (_I, True), "mode": (_S, True),
                            "filter": (_S, False)}, where, path)
        mode, filt = ext["mode"], ext.get("filter", "NONE")
        if mode not in _MODES or filt not in _FILTERS:
            raise FormatError(f"{where}: unknown mode {mode!r} or filter {filt!r}", path)
        b, off, n = ext["buffer"], int(ext.get("byteOffset", 0)), ext["byteLength"]
        if not 0 <= b < len(buffers) or off + n > len(buffers[b]):
            raise FormatError(f"{where}: bytes {off}..{off + n} of buffer {b} are not there", path)
        count, stride = ext["count"], ext["byteStride"]
        if count * stride != view.get("byteLength") or count * stride > _MAX_DECODED:
            raise FormatError(f"{where}: count x byteStride ({count} x {stride}) is not the view's byteLength", path)
        try:
            rows = meshopt.decode_gltf_buffer(buffers[b][off:off + n], count, stride, mode,
                                              None if filt == "NONE" else filt)
        except (ValueError, RuntimeError) as exc:
            raise FormatError(f"{where}: cannot decode ({exc})", path) from None
        out[i] = np.ascontiguousarray(rows).tobytes()
    return out
