"""Parameter specifications: default, valid range, neutral value and meaning.

Every condition declares its parameters here once; validation, documentation
and the Hypothesis strategies all read the same specification.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Param:
    """One tunable parameter of a condition, valid on the closed range [low, high]."""

    name: str
    default: float | int
    low: float | int
    high: float | int
    neutral: float | int
    doc: str
    integer: bool = False
    odd: bool = False

    def describe_range(self) -> str:
        """The valid range as a person reads it, e.g. ``odd integers in [1, 63]``."""
        kind = "odd integers" if self.odd else "integers" if self.integer else "numbers"
        return f"{kind} in [{self.low}, {self.high}]"

    def validate(self, condition: str, value: Any) -> float | int:
        """Return ``value`` as this parameter's type, or raise ``ValueError`` naming it."""
        where = f"{condition}: parameter {self.name!r}={value!r}"
        if isinstance(value, bool) or (not isinstance(value, (int, float)) and not _is_numpy_number(value)):
            raise ValueError(f"{where} is not a number; valid: {self.describe_range()}")
        if not math.isfinite(float(value)):
            raise ValueError(f"{where} is not finite; valid: {self.describe_range()}")
        if self.integer:
            if float(value) != int(value):
                raise ValueError(f"{where} is not an integer; valid: {self.describe_range()}")
            value = int(value)
        else:
            value = float(value)
        if not self.low <= value <= self.high:
            raise ValueError(f"{where} is out of range; valid: {self.describe_range()}")
        if self.odd and value % 2 == 0:
            raise ValueError(f"{where} is even; valid: {self.describe_range()}")
        return value


def _is_numpy_number(value: Any) -> bool:
    """True for numpy scalar numbers, without importing numpy here."""
    return type(value).__module__ == "numpy" and hasattr(value, "dtype") and value.dtype.kind in "iuf"


def resolve(condition: str, specs: tuple[Param, ...], given: dict[str, Any]) -> dict[str, float | int]:
    """Defaults overlaid with ``given``, each validated; unknown names are a ``ValueError``."""
    known = {p.name: p for p in specs}
    unknown = sorted(set(given) - set(known))
    if unknown:
        allowed = ", ".join(known) or "none"
        raise ValueError(f"{condition}: unknown parameter(s) {', '.join(map(repr, unknown))}; allowed: {allowed}")
    return {p.name: p.validate(condition, given.get(p.name, p.default)) for p in specs}
