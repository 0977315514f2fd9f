"""Checking and converting the keyword options given to plugins."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from mocapcompress.errors import OptionError
from mocapcompress.host.hookspecs import Option

__all__ = ["resolve_options", "parse_option_pairs", "parse_bool"]

_TRUE = {"true", "yes", "on", "1"}
_FALSE = {"false", "no", "off", "0"}


def parse_bool(value: Any, what: str) -> bool:
    """``True``/``False``, or their text forms (true/false, yes/no, on/off, 1/0); else OptionError."""
    if isinstance(value, bool):
        return value
    text = str(value).strip().lower()
    if text in _TRUE:
        return True
    if text in _FALSE:
        return False
    raise OptionError(f"{what}={value!r} must be true or false")


def _convert(value: Any, option: Option, key: str, owner: str) -> Any:
    if not isinstance(value, str) or option.type is str:
        return value
    text = value.strip()
    if option.type is bool:
        return parse_bool(text, f"{owner}: option {key}")
    try:
        return option.type(text)
    except (TypeError, ValueError):
        raise OptionError(f"{owner}: option {key}={value!r} must be {option.type.__name__}") from None


def resolve_options(owner: str, schema: Mapping[str, Option], given: Mapping[str, Any]) -> dict[str, Any]:
    """Defaults overlaid with ``given``, each value converted to its declared type.

    Parameters
    ----------
    owner : str
        Who the options are for, for messages ("writer 'gltf'").
    schema : mapping of str to Option
    given : mapping of str to Any
        Values, as Python objects or as CLI text.

    Raises
    ------
    OptionError
        For a key the schema does not declare (unknown options are an error,
        never silently ignored) or a value that does not convert.
    """
    unknown = sorted(set(given) - set(schema))
    if unknown:
        known = ", ".join(sorted(schema)) or "none"
        raise OptionError(f"{owner}: unknown option {', '.join(unknown)} (known: {known})")
    resolved = {k: o.default for k, o in schema.items()}
    for k, v in given.items():
        resolved[k] = _convert(v, schema[k], k, owner)
    return resolved


def parse_option_pairs(pairs: list[str] | None) -> dict[str, str]:
    """``["a=1", "b=x"]`` -> ``{"a": "1", "b": "x"}``; a pair without ``=`` is an error."""
    out: dict[str, str] = {}
    for pair in pairs or ():
        key, sep, value = pair.partition("=")
        if not sep or not key.strip():
            raise OptionError(f"--option {pair!r} must look like key=value")
        out[key.strip()] = value
    return out
