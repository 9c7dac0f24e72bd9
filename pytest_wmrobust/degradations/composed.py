"""Composed conditions: one visual and one temporal condition at once (``low_light+delay_5``).

The stream applies the visual part to every frame and the temporal part to which records reach the planner,
so a stale frame is also a dark one. Both parts draw from the composed condition's one seed (its own name
keys the randomness). Parameters are the parts' own, prefixed with the part's name (``low_light.gain``,
``delay_5.steps``), so severity, fuzzing and threshold examples treat a composed condition as any other.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, ClassVar, cast

from .condition import Condition
from .params import Param
from .temporal import TemporalCondition
from .visual import VisualCondition


class Composed(Condition):
    """A visual condition and a temporal one applied together; ``visual`` and ``temporal`` are the parts."""

    family: ClassVar[str] = "composed"
    part_names: ClassVar[tuple[str, str]] = ("", "")

    def __post_init__(self) -> None:
        super().__post_init__()
        from . import make

        for attr, part in zip(("_visual", "_temporal"), self.part_names, strict=True):
            own = {k[len(part) + 1 :]: v for k, v in self.params.items() if k.startswith(part + ".")}
            object.__setattr__(self, attr, make(part, **own))

    @property
    def parts(self) -> tuple[VisualCondition, TemporalCondition]:
        return self.visual, self.temporal

    @property
    def visual(self) -> VisualCondition:
        return cast(VisualCondition, self.__dict__["_visual"])

    @property
    def temporal(self) -> TemporalCondition:
        return cast(TemporalCondition, self.__dict__["_temporal"])


def composed_type(name: str, visual: type[Condition], temporal: type[Condition]) -> type[Composed]:
    """The class of ``visual_name+temporal_name``: its specs are the parts', prefixed with their names."""
    first, second = name.split("+")
    if not (issubclass(visual, VisualCondition) and issubclass(temporal, TemporalCondition)):
        raise ValueError(
            f"condition {name!r}: a composed condition is one visual and one temporal condition, visual first "
            f"({first} is {visual.family}, {second} is {temporal.family})"
        )
    specs: tuple[Param, ...] = tuple(
        replace(p, name=f"{part}.{p.name}") for part, kind in ((first, visual), (second, temporal)) for p in kind.specs
    )
    attrs: dict[str, Any] = {"specs": specs, "part_names": (first, second), "__doc__": f"{first} and {second}"}
    return type(f"Composed[{name}]", (Composed,), attrs)
