"""What a compression is asked to do, checked and converted once.

:class:`CompressionSettings` is built in one place, :meth:`CompressionSettings.from_options`,
from whatever the caller has: CLI flags, Python keyword arguments or a batch job's
stored options, all as ``name=value`` pairs whose values may be text. Every value is
checked and converted there; the pipeline stages only read the frozen result.

Values that depend on the clip (a tolerance in % of body height or in cm, a key count
from a ratio) are kept as given and resolved against the clip's
:class:`~mocapcompress.metrics.Reference` when the pipeline runs.
"""

from __future__ import annotations

import math
import re
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from mocapcompress.errors import OptionError
from mocapcompress.host.options import parse_bool, resolve_options
from mocapcompress.metrics import Reference

__all__ = ["CompressionSettings", "Tolerance", "DEFAULT_METHOD", "BUDGET_OPTIONS", "STAGE_OPTIONS", "budget_count"]

DEFAULT_METHOD = "saliency"

#: The host's budget modes, for every compressor; at most one is given.
BUDGET_OPTIONS = ("ratio", "num_keys", "tolerance")
#: The host's post-selection options (``docs/beyond.md``), for every compressor, with their defaults.
STAGE_OPTIONS: dict[str, Any] = {"fit": True, "refine": False, "interpolation": "linear", "contacts": False,
                                 "slide_tolerance": "0.5%", "steps": True, "error_cap": "15%"}

_TOL = re.compile(r"^\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*(mm|cm|m|%|units?)?\s*$")
_METRES = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}


@dataclass(frozen=True)
class Tolerance:
    """A distance bound as given: a number of scene units, of metres (``mm``/``cm``/``m``) or ``%`` of body height.

    Attributes
    ----------
    number : float
        Non-negative and finite.
    unit : {"units", "mm", "cm", "m", "%"}
    given : str or float
        The value as the caller wrote it (recorded in the output's metadata).
    what : str
        The option's name, for messages.
    """

    number: float
    unit: str
    given: Any
    what: str = "tolerance"

    @classmethod
    def parse(cls, value: Any, what: str = "tolerance") -> Tolerance:
        """``1cm``, ``5mm``, ``0.02m``, ``0.5%`` (of body height) or a number of scene units.

        Raises
        ------
        OptionError
            For anything else, or a negative or non-finite number.
        """
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            number, unit = float(value), "units"
        else:
            m = _TOL.match(str(value))
            if not m:
                raise OptionError(f"{what} {value!r} must look like 1cm, 5mm, 0.5% or a number of scene units")
            number, unit = float(m.group(1)), (m.group(2) or "units")
        if not math.isfinite(number) or number < 0:
            raise OptionError(f"{what} must be a non-negative number, got {value!r}")
        return cls(number, "units" if unit.startswith("unit") else unit, value, what)

    def scene_units(self, reference: Reference) -> float:
        """The bound in the clip's scene units.

        Raises
        ------
        OptionError
            For a metric bound on a clip whose unit is unknown.

        Warns
        -----
        UserWarning
            For a metric bound on a clip whose unit was guessed (``metadata["unit:source"] == "guess"``).
        """
        if self.unit == "%":
            return self.number / 100.0 * reference.body_height
        if self.unit in _METRES:
            if not reference.unit:
                raise OptionError(
                    f"{self.what} {self.given!r} is in {self.unit} but the clip's unit is unknown; "
                    f"give it in % of body height or in scene units"
                )
            meta = reference.clip.metadata
            if meta.get("unit:source") == "guess":
                # Usable (the guess is what every writer uses too) but not a measurement: say so once, one line.
                warnings.warn(f"{self.what} {self.given!r} rests on a guessed unit ({meta.get('unit:how', 'guessed')});"
                              f" declare the file's unit with -o unit=cm|mm|m|inch|NUMBER", stacklevel=2)
            return self.number * _METRES[self.unit] / reference.unit
        return self.number


def _cap(value: Any) -> Tolerance | None:
    """``error_cap``: a tolerance, or off."""
    if isinstance(value, str) and value.strip().lower() in ("off", "none", "false", "no"):
        return None
    return Tolerance.parse(value, "error_cap")


def budget_count(ratio: float, num_frames: int) -> int:
    """Keys for a ratio: ``max(2, round(ratio * F))``, never more than F."""
    if not 0.0 < ratio <= 1.0:
        raise OptionError(f"ratio must be in (0, 1], got {ratio}")
    return min(num_frames, max(2, round(ratio * num_frames)))


@dataclass(frozen=True)
class CompressionSettings:
    """Everything one compression is asked to do.

    Build it with :meth:`from_options`; the pipeline never sees raw option text.

    Attributes
    ----------
    method : str
        A registered compressor.
    method_options : dict
        The compressor's own options, converted to their declared types, defaults filled in.
    budget : {"own", "ratio", "num_keys", "tolerance"}
        ``own``: the compressor's own stopping rule.
    ratio : float or None
        With ``budget="ratio"``: keep ``max(2, round(ratio * F))`` keys.
    num_keys : int or None
        With ``budget="num_keys"``: keep exactly this many keys.
    tolerance : Tolerance or None
        With ``budget="tolerance"``: largest world joint error at any frame.
    fit : bool
        Optimised key values (the default: lower error at the same bytes); false stores the original poses.
    refine : bool
        Error-driven key placement at the same count.
    interpolation : {"linear", "cubic"}
    contacts : bool
        Add keys so planted feet slide at most ``slide_tolerance``.
    slide_tolerance : Tolerance
    steps : bool
        Key both sides of every step in the source (a T-pose first frame, a one-frame flip).
    error_cap : Tolerance or None
        Without a budget: keys are added wherever a joint would be further off than this
        (``off``/``none`` for the method's keys alone).
    """

    method: str = DEFAULT_METHOD
    method_options: dict[str, Any] = field(default_factory=dict)
    budget: Literal["own", "ratio", "num_keys", "tolerance"] = "own"
    ratio: float | None = None
    num_keys: int | None = None
    tolerance: Tolerance | None = None
    fit: bool = True
    refine: bool = False
    interpolation: Literal["linear", "cubic"] = "linear"
    contacts: bool = False
    slide_tolerance: Tolerance = field(default_factory=lambda: Tolerance.parse(STAGE_OPTIONS["slide_tolerance"],
                                                                               "slide_tolerance"))
    steps: bool = True
    error_cap: Tolerance | None = field(default_factory=lambda: Tolerance.parse(STAGE_OPTIONS["error_cap"],
                                                                                "error_cap"))

    @classmethod
    def from_options(cls, method: str | None = None, options: Mapping[str, Any] | None = None,
                     **keywords: Any) -> CompressionSettings:
        """Check and convert compression options given as Python values or as text.

        Parameters
        ----------
        method : str, optional
            Compressor name (``mocapcompress formats`` lists them); ``saliency`` by default.
        options, **keywords : str or value
            The host's options (``ratio``, ``num_keys``, ``tolerance``, ``fit``,
            ``refine``, ``interpolation``, ``contacts``, ``slide_tolerance``) and the
            compressor's own. A value of None counts as not given.

        Raises
        ------
        OptionError
            For an unknown option, a value that does not convert, or two budgets.
        UnknownFormatError
            For an unknown compressor.
        """
        from mocapcompress.host.registry import get_registry

        given = {k: v for k, v in {**(options or {}), **keywords}.items() if v is not None}
        name = method or DEFAULT_METHOD
        compressor = get_registry().compressor(name).item
        budgets = {k: given.pop(k) for k in BUDGET_OPTIONS if k in given}
        stage = {k: given.pop(k) for k in STAGE_OPTIONS if k in given}
        if len(budgets) > 1:
            raise OptionError(f"give only one of {', '.join(BUDGET_OPTIONS)} (got {', '.join(sorted(budgets))})")
        method_options = resolve_options(f"compressor {name!r}", compressor.options, given)
        ratio = num_keys = tolerance = None
        budget: Literal["own", "ratio", "num_keys", "tolerance"] = "own"
        if "ratio" in budgets:
            budget = "ratio"
            try:
                ratio = float(budgets["ratio"])
            except (TypeError, ValueError):
                raise OptionError(f"ratio {budgets['ratio']!r} must be a number in (0, 1]") from None
            budget_count(ratio, 1)  # the range check, before any work
        elif "num_keys" in budgets:
            budget = "num_keys"
            value = budgets["num_keys"]
            try:
                num_keys = int(value)
            except (TypeError, ValueError):
                raise OptionError(f"num_keys {value!r} must be an integer") from None
            if isinstance(value, float) and value != num_keys:
                raise OptionError(f"num_keys {value!r} must be an integer")
        elif "tolerance" in budgets:
            budget = "tolerance"
            tolerance = Tolerance.parse(budgets["tolerance"])
        interpolation = str(stage.get("interpolation", "linear")).strip().lower()
        if interpolation not in ("linear", "cubic"):
            raise OptionError(f"interpolation must be linear or cubic, got {stage['interpolation']!r}")
        return cls(
            method=name,
            method_options=method_options,
            budget=budget,
            ratio=ratio,
            num_keys=num_keys,
            tolerance=tolerance,
            fit=parse_bool(stage.get("fit", STAGE_OPTIONS["fit"]), "fit"),
            refine=parse_bool(stage.get("refine", False), "refine"),
            interpolation="cubic" if interpolation == "cubic" else "linear",
            contacts=parse_bool(stage.get("contacts", False), "contacts"),
            slide_tolerance=Tolerance.parse(stage.get("slide_tolerance", STAGE_OPTIONS["slide_tolerance"]),
                                            "slide_tolerance"),
            steps=parse_bool(stage.get("steps", True), "steps"),
            error_cap=_cap(stage.get("error_cap", STAGE_OPTIONS["error_cap"])),
        )

    @property
    def reshapes_values(self) -> bool:
        """Key values other than the original poses: fitted values or cubic tangents."""
        return self.fit or self.interpolation != "linear"

    def key_count(self, num_frames: int) -> int | None:
        """The exact key count the budget asks for on a clip of ``num_frames``, or None.

        Raises
        ------
        OptionError
            For ``num_keys`` below what every clip keeps (its first and last frame).
        """
        if self.ratio is not None:
            return budget_count(self.ratio, num_frames)
        if self.num_keys is not None:
            least = min(2, num_frames)
            if self.num_keys < least:
                raise OptionError(f"num_keys must be >= {least} (first and last frame), got {self.num_keys}")
            return min(num_frames, self.num_keys)
        return None

    def params(self, stages: bool = True) -> dict[str, Any]:
        """What the output's metadata records: the compressor's options, the budget as given and, with
        ``stages``, the stage options that differ from their defaults."""
        out = dict(self.method_options)
        if self.ratio is not None:
            out["ratio"] = self.ratio
        elif self.num_keys is not None:
            out["num_keys"] = self.num_keys
        elif self.tolerance is not None:
            out["tolerance"] = self.tolerance.given
        if not stages:
            return out
        stage = {"fit": self.fit, "refine": self.refine, "interpolation": self.interpolation,
                 "contacts": self.contacts, "slide_tolerance": self.slide_tolerance.given, "steps": self.steps,
                 "error_cap": "off" if self.error_cap is None else self.error_cap.given}
        out.update({k: v for k, v in stage.items() if v != STAGE_OPTIONS[k]})
        return out
