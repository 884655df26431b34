"""Declared parameters: one range table per configuration dataclass, one validator.

A configuration field is declared with :func:`spec`, which stores its range,
unit and description in the dataclass field metadata. :func:`check` validates
an instance against those ranges and is the single validator used at
construction, at node start-up and on a live parameter change; the node layer
builds its ROS parameter descriptors from the same metadata.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any


@dataclasses.dataclass(frozen=True)
class Spec:
    """Range and documentation of one parameter. ``choices`` replaces the range for strings."""

    lo: float | None = None
    hi: float | None = None
    unit: str = ""
    doc: str = ""
    read_only: bool = False
    choices: tuple[str, ...] | None = None
    nullable: bool = False

    def describe(self) -> str:
        if self.choices is not None:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        lo = "-inf" if self.lo is None else f"{self.lo:g}"
        hi = "inf" if self.hi is None else f"{self.hi:g}"
        unit = f" {self.unit}" if self.unit else ""
        return f"[{lo}, {hi}]{unit}"


def spec(default: Any, lo: float | None = None, hi: float | None = None, *, unit: str = "",
         doc: str = "", read_only: bool = False, choices: tuple[str, ...] | None = None,
         nullable: bool = False) -> Any:
    """A dataclass field carrying a :class:`Spec` in its metadata."""
    return dataclasses.field(
        default=default,
        metadata={"spec": Spec(lo, hi, unit, doc, read_only, choices, nullable)},
    )


def specs(cls_or_obj: Any) -> dict[str, Spec]:
    """Name -> Spec for every declared field of a configuration dataclass."""
    return {
        f.name: f.metadata["spec"]
        for f in dataclasses.fields(cls_or_obj)
        if "spec" in f.metadata
    }


def declared_names(*configs: Any, prefix: str = "") -> frozenset[str]:
    """The parameter names a node declares from ``configs`` (classes or instances): every
    spec'd field that is not nullable, with ``prefix``."""
    return frozenset(prefix + n for c in configs for n, s in specs(c).items() if not s.nullable)


def check_value(owner: str, name: str, s: Spec, value: Any) -> None:
    """Raise ``ValueError`` naming ``owner.name`` and its range if ``value`` is outside it."""
    where = f"{owner}.{name}" if owner else name
    if value is None:
        if s.nullable:
            return
        raise ValueError(f"{where} must be set; allowed {s.describe()}")
    if s.choices is not None:
        if value not in s.choices:
            raise ValueError(f"{where} = {value!r} is not allowed; allowed {s.describe()}")
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{where} = {value!r} must be a number in {s.describe()}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{where} = {value!r} must be finite, in {s.describe()}")
    if (s.lo is not None and v < s.lo) or (s.hi is not None and v > s.hi):
        raise ValueError(f"{where} = {value!r} is out of range {s.describe()}")


def check(obj: Any) -> None:
    """Validate every declared field of ``obj`` against its :class:`Spec`."""
    owner = type(obj).__name__
    for name, s in specs(obj).items():
        check_value(owner, name, s, getattr(obj, name))


def replace(obj: Any, **changes: Any) -> Any:
    """``dataclasses.replace`` that refuses unknown names; the result is validated."""
    known = specs(obj)
    unknown = sorted(set(changes) - set(known))
    if unknown:
        raise ValueError(
            f"{type(obj).__name__} has no parameter {', '.join(unknown)}; "
            f"known: {', '.join(sorted(known))}"
        )
    return dataclasses.replace(obj, **changes)
