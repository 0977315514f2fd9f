"""The glTF JSON objects the writer builds, and their serialisation, without pygltflib.

pygltflib stands on dataclasses-json and marshmallow: importing it takes 0.13 s on a 2-core
machine (more than the glTF write itself), and its serialiser walks every dataclass with
deep copies (25-45 ms for a 31-joint file). The writer only ever builds a document and prints
it, so it uses these plain objects instead; the reader still parses with pygltflib.

The classes carry pygltflib's names, fields, defaults and field order, and :meth:`GLTF2.gltf_to_json`
drops empty values by pygltflib's rule (``None``, and anything iterable of length 0, at any depth
of nested objects, but not inside an ``extensions`` object): a file comes out byte for byte as
pygltflib wrote it, so this is a change of speed only.
"""

from __future__ import annotations

import json
from typing import Any, ClassVar

__all__ = [
    "GLTF2", "Asset", "Node", "Accessor", "BufferView", "Buffer", "Mesh", "Primitive", "Attributes", "Skin",
    "Scene", "Animation", "AnimationChannel", "AnimationChannelTarget", "AnimationSampler",
]


class _List:
    """Default marker: a fresh empty list per object."""


class _Dict:
    """Default marker: a fresh empty dict per object."""


#: Every glTF property's first two fields.
_PROPERTY: tuple[tuple[str, Any], ...] = (("extensions", _Dict), ("extras", _Dict))


class _Object:
    """A glTF JSON object: attributes named and ordered as :attr:`fields` lists them."""

    #: ``(name, default)`` in JSON order; :class:`_List` / :class:`_Dict` give each object its own container.
    fields: ClassVar[tuple[tuple[str, Any], ...]] = ()
    names: ClassVar[frozenset[str]] = frozenset()

    def __init_subclass__(cls) -> None:
        cls.names = frozenset(name for name, _ in cls.fields)

    def __init__(self, **values: Any) -> None:
        for name, default in self.fields:
            object.__setattr__(self, name, [] if default is _List else {} if default is _Dict else default)
        for name, value in values.items():
            setattr(self, name, value)

    def __setattr__(self, name: str, value: Any) -> None:
        if name not in self.names:
            raise AttributeError(f"{type(self).__name__} has no field {name!r}")
        object.__setattr__(self, name, value)

    def __getattr__(self, name: str) -> Any:
        # Only reached for a name that is no field (every field is set in __init__); typed Any so the
        # writer can use the fields by name without an annotation per field.
        raise AttributeError(f"{type(self).__name__} has no field {name!r}")

    def as_dict(self) -> dict[str, Any]:
        """The object as JSON values, every field present (empty ones included)."""
        return {name: _plain(getattr(self, name)) for name, _ in self.fields}


def _plain(value: Any) -> Any:
    """``value`` with objects turned into dicts and tuples into lists (new containers throughout)."""
    if isinstance(value, _Object):
        return value.as_dict()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def drop_empty(doc: dict[str, Any]) -> dict[str, Any]:
    """Delete ``None`` and empty values from ``doc`` in place, as pygltflib does before printing.

    A value is tested before its own contents are cleaned, so an object left empty by the cleaning
    stays (``{}``); objects inside lists are cleaned too; an ``extensions`` object is kept as given.
    """
    for key, value in list(doc.items()):
        if value is None or (hasattr(value, "__iter__") and len(value) == 0):
            del doc[key]
        elif isinstance(value, dict) and key != "extensions":
            drop_empty(value)
        elif isinstance(value, list):
            for item in value:
                if isinstance(item, dict):
                    drop_empty(item)
    return doc


class Asset(_Object):
    fields = (*_PROPERTY, ("generator", None), ("copyright", None), ("version", "2.0"), ("minVersion", None))


class Node(_Object):
    fields = (*_PROPERTY, ("mesh", None), ("skin", None), ("rotation", None), ("translation", None),
              ("scale", None), ("children", _List), ("matrix", None), ("camera", None), ("name", None))


class Accessor(_Object):
    fields = (*_PROPERTY, ("bufferView", None), ("byteOffset", 0), ("componentType", None), ("normalized", False),
              ("count", None), ("type", None), ("sparse", None), ("max", _List), ("min", _List), ("name", None))


class BufferView(_Object):
    fields = (*_PROPERTY, ("buffer", None), ("byteOffset", 0), ("byteLength", None), ("byteStride", None),
              ("target", None), ("name", None))


class Buffer(_Object):
    fields = (*_PROPERTY, ("uri", None), ("byteLength", None))


class Attributes(_Object):
    # pygltflib's Attributes is no property: no extensions or extras
    fields = (("POSITION", None), ("NORMAL", None), ("TANGENT", None), ("TEXCOORD_0", None), ("TEXCOORD_1", None),
              ("COLOR_0", None), ("JOINTS_0", None), ("WEIGHTS_0", None))


class Primitive(_Object):
    fields = (*_PROPERTY, ("attributes", None), ("indices", None), ("mode", 4), ("material", None),
              ("targets", _List))


class Mesh(_Object):
    fields = (*_PROPERTY, ("primitives", _List), ("weights", _List), ("name", None))


class Skin(_Object):
    fields = (*_PROPERTY, ("inverseBindMatrices", None), ("skeleton", None), ("joints", _List), ("name", None))


class Scene(_Object):
    fields = (*_PROPERTY, ("name", None), ("nodes", _List))


class AnimationChannelTarget(_Object):
    fields = (*_PROPERTY, ("node", None), ("path", None))


class AnimationChannel(_Object):
    fields = (*_PROPERTY, ("sampler", None), ("target", None))


class AnimationSampler(_Object):
    fields = (*_PROPERTY, ("input", None), ("interpolation", "LINEAR"), ("output", None))


class Animation(_Object):
    fields = (*_PROPERTY, ("name", None), ("channels", _List), ("samplers", _List))


class GLTF2(_Object):
    fields = (*_PROPERTY, ("accessors", _List), ("animations", _List), ("asset", None), ("bufferViews", _List),
              ("buffers", _List), ("cameras", _List), ("extensionsUsed", _List), ("extensionsRequired", _List),
              ("images", _List), ("materials", _List), ("meshes", _List), ("nodes", _List), ("samplers", _List),
              ("scene", None), ("scenes", _List), ("skins", _List), ("textures", _List))

    def gltf_to_json(self, separators: tuple[str, str] | None = None, indent: int | str | None = "  ") -> str:
        """The document as JSON text: empty values dropped (:func:`drop_empty`), non-ASCII escaped, no NaN."""
        return json.dumps(drop_empty(self.as_dict()), ensure_ascii=True, allow_nan=False, skipkeys=True,
                          separators=separators, indent=indent)
