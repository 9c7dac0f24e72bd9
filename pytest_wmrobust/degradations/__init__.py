"""The ten sensing degradations of the paper's Table 1, by name.

>>> from pytest_wmrobust import degradations
>>> cond = degradations.make("motion_blur", kernel=15)
>>> cond.family, cond.params
('visual', {'kernel': 15, 'angle': 0.0})

Visual conditions build per-episode state with ``cond.episode(seed, frame_shape)``
and degrade a frame with ``.apply(frame, t)``; temporal conditions are consumed
by :class:`pytest_wmrobust.sensing.SensingStream`. Defaults are Table 1's;
every parameter's valid range is in ``cond.specs`` and :func:`describe`.
"""

from __future__ import annotations

from typing import Any

from .condition import Condition
from .params import Param
from .temporal import Delay5, Delay10, FrameLoss, SubstitutionCurrent, SubstitutionPrior, TemporalCondition
from .visual import LowLight, MotionBlur, Overexposure, TransientOcclusion, VisualCondition
from .water_drop import WaterDrop

_TYPES: dict[str, type[Condition]] = {
    "low_light": LowLight,
    "overexposure": Overexposure,
    "motion_blur": MotionBlur,
    "transient_occlusion": TransientOcclusion,
    "water_drop": WaterDrop,
    "frame_loss": FrameLoss,
    "substitution_prior": SubstitutionPrior,
    "substitution_current": SubstitutionCurrent,
    "delay_5": Delay5,
    "delay_10": Delay10,
}

CONDITIONS: tuple[str, ...] = tuple(_TYPES)
VISUAL: tuple[str, ...] = tuple(n for n, t in _TYPES.items() if t.family == "visual")
TEMPORAL: tuple[str, ...] = tuple(n for n, t in _TYPES.items() if t.family == "temporal")


def _check_name(name: str) -> type[Condition]:
    try:
        return _TYPES[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown condition {name!r}; allowed: {', '.join(CONDITIONS)}") from None


def make(name: str, **params: Any) -> Condition:
    """The condition ``name`` with Table 1's defaults, overridden by ``params`` (validated)."""
    return _check_name(name)(name, params)


def specs(name: str) -> tuple[Param, ...]:
    """The parameter specifications (default, range, neutral value) of condition ``name``."""
    return _check_name(name).specs


def describe() -> str:
    """A plain-text table of every condition's parameters and valid ranges."""
    lines = []
    for name, kind in _TYPES.items():
        for p in kind.specs:
            lines.append(
                f"{name:<22}{kind.family:<10}{p.name:<10}default {p.default:<6} {p.describe_range():<28} {p.doc}"
            )
    return "\n".join(lines)


__all__ = [
    "CONDITIONS",
    "TEMPORAL",
    "VISUAL",
    "Condition",
    "Param",
    "TemporalCondition",
    "VisualCondition",
    "describe",
    "make",
    "specs",
]
