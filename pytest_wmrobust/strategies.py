"""Hypothesis strategies over every condition's valid parameters, for users' own tests.

>>> from hypothesis import given
>>> from pytest_wmrobust import strategies
>>> @given(strategies.conditions(family="visual"))
... def test_my_encoder_is_stable(cond): ...

Ranges come from the same parameter specifications that ``make`` validates
against, so a drawn condition is always valid. Each parameter shrinks toward
its neutral value (the identity for a severity parameter: gain 1, blur kernel
1, frame-loss p 0), so a failing example shrinks to the mildest setting that
still fails.
"""

from __future__ import annotations

from typing import Any

from hypothesis import strategies as st

from . import degradations
from .degradations import Condition, Param

GRID = 1000  # resolution of real parameters: 1/1000 of their range


def parameter(spec: Param) -> st.SearchStrategy[Any]:
    """Values valid for one parameter specification, shrinking toward ``spec.neutral``."""
    if spec.odd:
        return _toward(int(spec.neutral) // 2, int(spec.low) // 2, int(spec.high) // 2, st.integers).map(
            lambda k: 2 * k + 1
        )
    if spec.integer:
        return _toward(int(spec.neutral), int(spec.low), int(spec.high), st.integers)
    return _toward(float(spec.neutral), float(spec.low), float(spec.high), _grid)


def _grid(low: float, high: float) -> st.SearchStrategy[float]:
    """Reals in [low, high] on a grid of ``GRID`` steps: integers shrink to the smallest that fails, floats would
    shrink to the 'simplest' (1.0 before 0.7), so the mildest failing setting is found to 1/GRID of the range."""
    return st.integers(0, GRID).map(lambda k: low + (high - low) * k / GRID)


def _toward(neutral: Any, low: Any, high: Any, between: Any) -> st.SearchStrategy[Any]:
    """Values in [low, high] drawn as a distance from ``neutral`` (Hypothesis shrinks distances toward 0)."""
    up = between(0, high - neutral).map(lambda d: min(high, neutral + d))
    down = between(0, neutral - low).map(lambda d: max(low, neutral - d))
    return (
        st.one_of(*[s for s, room in ((up, high > neutral), (down, neutral > low)) if room])
        if high > low
        else st.just(neutral)
    )


def params(name: str, history: int = 3, **fixed: Any) -> st.SearchStrategy[dict[str, Any]]:
    """Parameter dicts for condition ``name`` (windows of ``history``); keywords pin a parameter (value or strategy)."""
    if name == "substitution_prior" and "position" not in fixed:
        fixed["position"] = st.integers(1, max(1, history - 2))
    specs = {p.name: p for p in degradations.specs(name)}
    unknown = sorted(set(fixed) - set(specs))
    if unknown:
        raise ValueError(f"{name}: unknown parameter(s) {', '.join(map(repr, unknown))}; allowed: {', '.join(specs)}")
    parts = {}
    for key, spec in specs.items():
        value = fixed.get(key, parameter(spec))
        parts[key] = value if isinstance(value, st.SearchStrategy) else st.just(value)
    return st.fixed_dictionaries(parts)


def condition(name: str, history: int = 3, **fixed: Any) -> st.SearchStrategy[Condition]:
    """Conditions ``name`` with parameters drawn over their valid ranges (for windows of ``history``)."""
    return params(name, history, **fixed).map(lambda p: degradations.make(name, **p))


def conditions(family: str | None = None, history: int = 3) -> st.SearchStrategy[Condition]:
    """Any of the ten conditions (or of one ``family``: ``"visual"``/``"temporal"``), parameters drawn."""
    names = {None: degradations.CONDITIONS, "visual": degradations.VISUAL, "temporal": degradations.TEMPORAL}
    if family not in names:
        raise ValueError(f"unknown family {family!r}; allowed: 'visual', 'temporal' or None")
    return st.one_of([condition(n, history=history) for n in names[family]])
