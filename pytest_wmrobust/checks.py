"""One stage-check value for every suite: metric, value, threshold, direction, passed.

The sensing and cube suites, fuzzing, breaking points, recovery and the report
all judge a stage through :class:`StageCheck`, so a value means the same
verdict everywhere: NaN (a stage that could not be measured, e.g. a residual
when the context did not shift) fails in every suite.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

# direction -> (how the threshold reads, the comparison that passes)
DIRECTIONS: dict[str, tuple[str, Callable[[float, float], bool]]] = {
    "below": ("<", lambda v, t: v < t),
    "at_least": (">=", lambda v, t: v >= t),
    "above": (">", lambda v, t: v > t),
}


@dataclass(frozen=True)
class StageCheck:
    """One threshold check of one stage: ``value`` against ``threshold`` in ``direction``."""

    check: str  # representation_shift, prediction_residual, planner_preference, task_outcome, recovery
    metric: str
    value: float
    threshold: float
    direction: str  # "below", "at_least" or "above"

    def __post_init__(self) -> None:
        if self.direction not in DIRECTIONS:
            raise ValueError(f"unknown check direction {self.direction!r}; allowed: {', '.join(DIRECTIONS)}")

    @property
    def passed(self) -> bool:
        """The check holds; a NaN value never does (nothing was measured to pass with)."""
        value = float(self.value)
        return not math.isnan(value) and DIRECTIONS[self.direction][1](value, float(self.threshold))

    @property
    def rule(self) -> str:
        """``metric < threshold`` as the check requires it."""
        return f"{self.metric} {DIRECTIONS[self.direction][0]} {self.threshold:g}"

    def to_dict(self) -> dict:
        return {"check": self.check, "metric": self.metric, "value": self.value, "threshold": self.threshold,
                "direction": self.direction, "passed": self.passed}


def representation(value: float, repr_max: float) -> StageCheck:
    return StageCheck("representation_shift", "d_repr", value, repr_max, "below")


def prediction(value: float, residual_max: float) -> StageCheck:
    return StageCheck("prediction_residual", "D5/Dcontext", value, residual_max, "below")


def planning(value: float, same_top_min: float) -> StageCheck:
    return StageCheck("planner_preference", "same_top_fraction", value, same_top_min, "at_least")


def outcome(value: float, dsr_lower_min: float) -> StageCheck:
    return StageCheck("task_outcome", "dSR_ci_low", value, dsr_lower_min, "above")


def recovery(value: float, recovery_min: float) -> StageCheck:
    return StageCheck("recovery", "toward_clean_fraction", value, recovery_min, "at_least")


STAGES = ("representation", "prediction", "planning")  # the internal stages, in order


def internal(values: dict, threshold: Callable[[str], float]) -> dict[str, StageCheck]:
    """The three internal stage checks on aggregated Stage 1-3 ``values`` (``stages.aggregate_internal``).

    ``threshold(key)`` gives the run's ``repr_max``, ``residual_max`` and ``same_top_min``.
    """
    return {
        "representation": representation(values["d_repr"], threshold("repr_max")),
        "prediction": prediction(values["residual"], threshold("residual_max")),
        "planning": planning(values["same_top_fraction"], threshold("same_top_min")),
    }
