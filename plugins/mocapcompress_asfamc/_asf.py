"""Parsing Acclaim skeleton files (ASF) into plain, validated records.

The ASF format (Acclaim Skeleton File Definition v1.10) is line based:
``:keyword`` lines open sections (``:version``, ``:name``, ``:units``,
``:documentation``, ``:root``, ``:bonedata``, ``:hierarchy``), ``#`` starts a
comment anywhere, and commas and parentheses count as whitespace (which is
how ``limits (-160.0 20.0)`` reads as two numbers). Every record keeps the
line it came from so later checks (the AMC against the skeleton) can point at
the definition.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from mocapcompress.errors import FormatError

from ._text import is_number, read_text, strip_comment

__all__ = ["Asf", "Bone", "Root", "parse_asf", "SECTIONS", "DOFS"]

SECTIONS = ("version", "name", "units", "documentation", "root", "bonedata", "hierarchy")
DOFS = ("rx", "ry", "rz", "tx", "ty", "tz", "l")
ROOT_TOKENS = ("TX", "TY", "TZ", "RX", "RY", "RZ")
# Keys a bone block may hold; bodymass and cofmass are spec fields we carry but do not use.
BONE_KEYS = ("id", "name", "direction", "length", "axis", "dof", "limits", "bodymass", "cofmass")
_AXIS_ORDER = re.compile(r"^[XYZ]{1,3}$")
#: Largest magnitude of a number (beyond it, offsets and world positions overflow).
MAX_VALUE = 1e12
_SEPARATORS = str.maketrans({",": " ", "(": " ", ")": " "})


@dataclass(frozen=True)
class Root:
    """The ``:root`` section.

    ``order`` lists the AMC root channels (upper case, e.g. ``TX TY TZ RX RY
    RZ``); its rotation tokens are also the order of rotation about fixed
    axes. ``axis`` is the rotation order of the preset ``orientation``.
    """

    order: tuple[str, ...]
    axis: str
    position: NDArray[np.float64]
    orientation: NDArray[np.float64]
    line: int


@dataclass(frozen=True)
class Bone:
    """One ``begin``..``end`` block of ``:bonedata``.

    ``direction`` (3,) is the unit bone direction in the global rest frame,
    ``axis`` (3,) the angles of the bone's local frame about the letters of
    ``axis_order`` (e.g. ``"XYZ"``), ``dof`` the AMC channels in file order
    (lower case: ``rx ry rz tx ty tz l``), ``limits`` one ``(min, max)`` per dof.
    """

    name: str
    id: int | None
    direction: NDArray[np.float64]
    length: float
    axis: NDArray[np.float64]
    axis_order: str
    dof: tuple[str, ...]
    limits: tuple[tuple[float, float], ...]
    line: int


@dataclass(frozen=True)
class Asf:
    """A parsed skeleton: bones in file order and the hierarchy as a parent map."""

    path: str
    version: str
    name: str
    units: dict[str, str]
    documentation: str
    root: Root
    bones: dict[str, Bone]
    parents: dict[str, str]          # bone name -> parent name ("root" for the root's children)
    children: dict[str, list[str]] = field(default_factory=dict)  # name -> children, hierarchy order

    @property
    def length_unit(self) -> float:
        """The ``:units length`` multiplier (1.0 when absent)."""
        return float(self.units.get("length", "1.0"))

    @property
    def degrees(self) -> bool:
        """True when ``:units angle`` is ``deg`` (the default)."""
        return self.units.get("angle", "deg") == "deg"


def _floats(tokens: list[str], n: int, what: str, path: str, line: int, limits: bool = False) -> NDArray[np.float64]:
    if len(tokens) != n:
        raise FormatError(f"{what} needs {n} number{'s' * (n != 1)}, got {len(tokens)}", path, line)
    try:
        values = np.array([float(t) for t in tokens])
    except ValueError:
        bad = next(t for t in tokens if not is_number(t))
        raise FormatError(f"{what}: {bad!r} is not a number", path, line) from None
    ok = (np.abs(values) <= MAX_VALUE) | (limits & np.isinf(values))  # limits may be open: (-inf inf)
    if not np.all(ok):  # NaN is never ok
        bad = tokens[int(np.argmin(ok))]
        kind = "is not finite" if not np.isfinite(float(bad)) else f"is beyond +-{MAX_VALUE:g}"
        raise FormatError(f"{what}: {bad!r} {kind}", path, line)
    return values


class _Parser:
    """One pass over the lines; a method per section consumes that section's lines."""

    def __init__(self, path: str, text: str) -> None:
        self.path = path
        self.lines: list[tuple[int, list[str], str]] = []
        # A missing section is reported at the end of the file, where it was looked for last.
        self.last_line = max(len(text.splitlines()), 1)
        for no, raw in enumerate(text.splitlines(), 1):
            body = strip_comment(raw)
            tokens = body.translate(_SEPARATORS).split()
            if tokens:
                self.lines.append((no, tokens, body.strip()))
        self.pos = 0
        self.seen: dict[str, int] = {}
        self.version = ""
        self.name = ""
        self.units: dict[str, str] = {}
        self.doc: list[str] = []
        self.root: Root | None = None
        self.bones: dict[str, Bone] = {}
        self.hierarchy: list[tuple[int, str, list[str]]] = []
        self.hierarchy_line: int | None = None

    def error(self, message: str, line: int | None) -> FormatError:
        return FormatError(message, self.path, line)

    def body(self) -> list[tuple[int, list[str], str]]:
        """The lines up to the next ``:keyword`` line."""
        start = self.pos
        while self.pos < len(self.lines) and not self.lines[self.pos][1][0].startswith(":"):
            self.pos += 1
        return self.lines[start:self.pos]

    def parse(self) -> None:
        while self.pos < len(self.lines):
            no, tokens, _ = self.lines[self.pos]
            head = tokens[0]
            if not head.startswith(":"):
                raise self.error(f"expected a ':keyword' section, got {head!r}", no)
            key = head[1:].lower()
            if key not in SECTIONS:
                known = ", ".join(":" + s for s in SECTIONS)
                raise self.error(f"unknown section {head!r} (known: {known})", no)
            if key in self.seen:
                raise self.error(f"section :{key} appears twice (first at line {self.seen[key]})", no)
            self.seen[key] = no
            self.pos += 1
            getattr(self, "_" + key)(no, tokens[1:])
        for key in ("root", "bonedata", "hierarchy"):
            if key not in self.seen:
                raise self.error(f"no :{key} section", self.last_line)

    def _version(self, no: int, rest: list[str]) -> None:
        self.version = " ".join(rest)
        self._no_body("version")

    def _name(self, no: int, rest: list[str]) -> None:
        self.name = " ".join(rest)
        self._no_body("name")

    def _no_body(self, key: str) -> None:
        lines = self.body()
        if lines:
            raise self.error(f"unexpected {lines[0][1][0]!r} after :{key}", lines[0][0])

    def _units(self, no: int, rest: list[str]) -> None:
        for line, tokens, _ in self.body():
            if len(tokens) != 2:
                raise self.error(f":units entries are 'name value', got {' '.join(tokens)!r}", line)
            key, value = tokens[0].lower(), tokens[1]
            if key == "angle":
                value = value.lower()
                if value not in ("deg", "rad"):
                    raise self.error(f"angle unit must be deg or rad, got {tokens[1]!r}", line)
            elif key in ("mass", "length"):
                if not is_number(value) or not 1e-9 <= float(value) <= MAX_VALUE:
                    raise self.error(f"{key} unit must be a positive number (1e-9 to 1e12), got {value!r}", line)
            self.units[key] = value

    def _documentation(self, no: int, rest: list[str]) -> None:
        self.doc = ([" ".join(rest)] if rest else []) + [text for _, _, text in self.body()]

    def _root(self, no: int, rest: list[str]) -> None:
        values: dict[str, tuple[int, list[str]]] = {}
        for line, tokens, _ in self.body():
            key = tokens[0].lower()
            if key not in ("order", "axis", "position", "orientation"):
                raise self.error(f"unknown :root entry {tokens[0]!r}", line)
            values[key] = (line, tokens[1:])
        line, order = values.get("order", (no, ["TX", "TY", "TZ", "RX", "RY", "RZ"]))
        order = [t.upper() for t in order]
        for t in order:
            if t not in ROOT_TOKENS:
                raise self.error(f"root order token {t!r} is not one of {' '.join(ROOT_TOKENS)}", line)
        if len(set(order)) != len(order):
            raise self.error("root order repeats a channel", line)
        line, axis = values.get("axis", (no, ["XYZ"]))
        axis_order = "".join(axis).upper()
        if len(axis) != 1 or len(axis_order) != 3 or set(axis_order) != set("XYZ"):
            raise self.error(f"root axis must be an order of X, Y, Z, got {' '.join(axis)!r}", line)
        line, tokens = values.get("position", (no, ["0", "0", "0"]))
        pos = _floats(tokens, 3, "root position", self.path, line)
        line, tokens = values.get("orientation", (no, ["0", "0", "0"]))
        ori = _floats(tokens, 3, "root orientation", self.path, line)
        self.root = Root(tuple(order), axis_order, pos, ori, no)

    def _bonedata(self, no: int, rest: list[str]) -> None:
        block: list[tuple[int, list[str]]] | None = None
        begin = no
        for line, tokens, _ in self.body():
            key = tokens[0].lower()
            if key == "begin":
                if block is not None:
                    raise self.error(f"'begin' inside the bone block opened at line {begin} (missing 'end')", line)
                block, begin = [], line
            elif key == "end":
                if block is None:
                    raise self.error("'end' without 'begin'", line)
                bone = self._bone(begin, block)
                if bone.name in self.bones:
                    first = self.bones[bone.name].line
                    raise self.error(f"bone {bone.name!r} is defined twice (first at line {first})", begin)
                self.bones[bone.name] = bone
                block = None
            elif block is None:
                raise self.error(f"{tokens[0]!r} outside a begin..end bone block", line)
            else:
                block.append((line, tokens))
        if block is not None:
            raise self.error("bone block has no 'end'", begin)

    def _bone(self, begin: int, block: list[tuple[int, list[str]]]) -> Bone:
        fields: dict[str, tuple[int, list[str]]] = {}
        current = None
        for line, tokens in block:
            key = tokens[0].lower()
            if key in BONE_KEYS:
                if key in fields:
                    # CMU files repeat 'length' with the same value; a different value is ambiguous.
                    if fields[key][1] != tokens[1:]:
                        raise self.error(f"bone entry {key!r} is given twice with different values", line)
                    continue
                fields[key] = (line, tokens[1:])
                current = key
            elif current == "limits":
                # Limits continue on following lines: one (min max) pair per line.
                fields["limits"][1].extend(tokens)
            else:
                raise self.error(f"unknown bone entry {tokens[0]!r}", line)
        if "name" not in fields or len(fields["name"][1]) != 1:
            raise self.error("bone block has no single 'name'", begin)
        line, (name,) = fields["name"]
        if name == "root":
            raise self.error("'root' is reserved for the :root section and cannot name a bone", line)
        for key in ("direction", "length", "axis"):
            if key not in fields:
                raise self.error(f"bone {name!r} has no {key!r}", begin)
        direction = _floats(fields["direction"][1], 3, f"bone {name!r} direction", self.path, fields["direction"][0])
        length = float(_floats(fields["length"][1], 1, f"bone {name!r} length", self.path, fields["length"][0])[0])
        if length < 0:
            raise self.error(f"bone {name!r} has a negative length {length:g}", fields["length"][0])
        norm = float(np.linalg.norm(direction))
        if norm == 0 and length > 0:
            raise self.error(f"bone {name!r} has length but a zero direction", fields["direction"][0])
        direction = direction / norm if norm > 0 else direction
        line, axis_tokens = fields["axis"]
        if (len(axis_tokens) != 4 or not _AXIS_ORDER.match(axis_tokens[3].upper())
                or set(axis_tokens[3].upper()) != set("XYZ")):
            raise self.error(f"bone {name!r} axis must be three angles and an order such as XYZ", line)
        axis = _floats(axis_tokens[:3], 3, f"bone {name!r} axis", self.path, line)
        dof: tuple[str, ...] = ()
        if "dof" in fields:
            line, tokens = fields["dof"]
            dof = tuple(t.lower() for t in tokens)
            for t in dof:
                if t not in DOFS:
                    raise self.error(f"bone {name!r}: dof {t!r} is not one of {' '.join(DOFS)}", line)
            if len(set(dof)) != len(dof):
                raise self.error(f"bone {name!r} repeats a dof", line)
        limits: tuple[tuple[float, float], ...] = ()
        if "limits" in fields:
            line, tokens = fields["limits"]
            values = _floats(tokens, 2 * len(dof), f"bone {name!r} limits (one pair per dof)", self.path, line,
                             limits=True)
            limits = tuple((float(a), float(b)) for a, b in values.reshape(-1, 2))
        bone_id = None
        if "id" in fields:
            bone_id = int(_floats(fields["id"][1], 1, f"bone {name!r} id", self.path, fields["id"][0])[0])
        return Bone(name, bone_id, direction, length, axis, axis_tokens[3].upper(), dof, limits, begin)

    def _hierarchy(self, no: int, rest: list[str]) -> None:
        self.hierarchy_line = no
        lines = self.body()
        inside = False
        for line, tokens, _ in lines:
            key = tokens[0].lower()
            if key == "begin" and len(tokens) == 1:
                inside = True
            elif key == "end" and len(tokens) == 1:
                inside = False
            elif not inside:
                raise self.error(f"hierarchy entry {tokens[0]!r} outside begin..end", line)
            else:
                self.hierarchy.append((line, tokens[0], tokens[1:]))
        if inside:
            raise self.error("hierarchy has no 'end'", no)

    def links(self) -> tuple[dict[str, str], dict[str, list[str]]]:
        """Check the hierarchy against the bones; return the parent and children maps."""
        parents: dict[str, str] = {}
        children: dict[str, list[str]] = {"root": []}
        where: dict[str, int] = {}
        for line, parent, kids in self.hierarchy:
            for name in [parent, *kids]:
                if name != "root" and name not in self.bones:
                    raise self.error(f"hierarchy names bone {name!r}, which :bonedata does not define", line)
            for kid in kids:
                if kid == "root":
                    raise self.error("the root cannot be a child", line)
                if kid in parents:
                    raise self.error(f"bone {kid!r} already has parent {parents[kid]!r} (line {where[kid]})", line)
                parents[kid] = parent
                where[kid] = line
                children.setdefault(parent, []).append(kid)
        for name, bone in self.bones.items():
            if name not in parents:
                raise self.error(
                    f"bone {name!r} (defined at line {bone.line}) is not attached to the hierarchy", self.hierarchy_line
                )
        for name in self.bones:
            # Walk up to the root; a walk that revisits a bone is a cycle.
            seen, up = {name}, parents[name]
            while up != "root":
                if up in seen:
                    raise self.error(f"cyclic hierarchy: bone {name!r} is its own ancestor", where[name])
                seen.add(up)
                up = parents[up]
        return parents, children


def parse_asf(path: str | os.PathLike[str]) -> Asf:
    """Parse the ASF file at ``path``.

    Raises
    ------
    FormatError
        With the file and line of the first problem: an unknown section or
        entry, a malformed number, a hierarchy naming an undefined bone, a bone
        with two parents, a cycle, or a bone outside the hierarchy.
    """
    path = os.fspath(path)
    p = _Parser(path, read_text(path))
    p.parse()
    parents, children = p.links()
    assert p.root is not None
    return Asf(path, p.version, p.name, p.units, "\n".join(p.doc), p.root, p.bones, parents, children)
