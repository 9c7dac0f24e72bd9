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
    """The condition class behind ``name``: one of the ten, or a user's (installed entry point or module path)."""
    if not isinstance(name, str):
        raise ValueError(f"unknown condition {name!r}; allowed: {', '.join(CONDITIONS)}")
    if name in _TYPES:
        return _TYPES[name]
    if name not in _EXTRA:
        if "+" in name:
            parts = name.split("+")
            if len(parts) != 2 or not all(parts):
                raise ValueError(f"condition {name!r}: compose exactly two, as visual+temporal (low_light+delay_5)")
            from .composed import composed_type

            _EXTRA[name] = composed_type(name, _check_name(parts[0]), _check_name(parts[1]))
        else:
            _EXTRA[name] = _import_condition(name)
    return _EXTRA[name]


_EXTRA: dict[str, type[Condition]] = {}  # users' conditions by the name a run gave them, imported once


def _import_condition(name: str) -> type[Condition]:
    import importlib

    from .. import registry

    kind = registry.added("condition", name)
    source = "a pytest_wmrobust_add_conditions hook"
    if kind is None:
        source = registry.condition_source(name)  # ValueError for a name that is neither
        module_name, _, attr = source.partition(":")
        try:
            kind = getattr(importlib.import_module(module_name), attr)
        except (ImportError, AttributeError) as err:
            raise ValueError(f"condition {name!r}: cannot load {source!r}: {err}") from None
    if not (isinstance(kind, type) and issubclass(kind, (VisualCondition, TemporalCondition))):
        raise ValueError(
            f"condition {name!r}: {source!r} is {kind!r}, not a VisualCondition or TemporalCondition subclass"
        )
    return kind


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
