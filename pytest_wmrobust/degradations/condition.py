"""The condition object every degradation shares: a name, a family, its parameters.

A condition is a pure description; randomness lives in the per-episode state it
builds (``episode``), seeded by the caller, so one condition serves every task.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

from .params import Param, resolve

if TYPE_CHECKING:
    from .temporal import TemporalCondition
    from .visual import VisualCondition

REFERENCE_WIDTH = 224  # spatial parameters are defined at the paper's 224 px camera


@dataclass(frozen=True, eq=False)
class Condition:
    """A named sensing degradation with validated parameters (see ``make``)."""

    name: str
    params: dict[str, Any] = field(default_factory=dict)
    family: ClassVar[str] = ""
    specs: ClassVar[tuple[Param, ...]] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", resolve(self.name, self.specs, dict(self.params)))

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.params.items())
        return f"{self.name}({args})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Condition) and (self.name, self.params) == (other.name, other.params)

    def __hash__(self) -> int:
        return hash((self.name, tuple(sorted(self.params.items()))))

    @property
    def parts(self) -> tuple[VisualCondition | None, TemporalCondition | None]:
        """What acts on pixels and what on which records reach the planner (each family says which it is)."""
        raise NotImplementedError

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description: name, family and parameters."""
        return {"name": self.name, "family": self.family, "params": dict(self.params)}
