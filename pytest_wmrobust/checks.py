"""One stage-check value for every suite: metric, value, threshold, direction, passed.

The sensing and cube suites, fuzzing, breaking points, recovery and the report
all judge a stage through :class:`StageCheck`, so a value means the same
verdict everywhere: NaN (a stage that could not be measured, e.g. a residual
when the context did not shift) fails in every suite. A check whose outcome the
sample size alone fixes (Stage 4 on too few tasks) is *undecidable*: it says
why and how many tasks would decide it, and is reported apart, neither passed
nor failed.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

# direction -> (how the threshold reads, the comparison that passes)
DIRECTIONS: dict[str, tuple[str, Callable[[float, float], bool]]] = {
    "below": ("<", lambda v, t: v < t),
    "at_most": ("<=", lambda v, t: v <= t),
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
    direction: str  # "below", "at_most", "at_least" or "above"
    undecidable: str = ""  # why no result at this sample size could pass (empty: the check decides)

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

    @property
    def outcome(self) -> str:
        """``passed``, ``failed`` or ``undecidable``."""
        return "undecidable" if self.undecidable else "passed" if self.passed else "failed"

    def message(self, where: str) -> str:
        """The verdict line: check, where, metric = value, and what it needs."""
        return f"{self.check} under {where}: {self.metric} = {self.value:.4g}, needs {self.rule}"

    def to_dict(self) -> dict:
        return {
            "check": self.check,
            "metric": self.metric,
            "value": self.value,
            "threshold": self.threshold,
            "direction": self.direction,
            "passed": self.passed,
            "outcome": self.outcome,
            "undecidable": self.undecidable,
        }


class StageFailure(AssertionError):
    """A stage check that failed: its message is the whole verdict (the plugin shows it without a traceback)."""


def representation(value: float, repr_max: float) -> StageCheck:
    return StageCheck("representation_shift", "d_repr", value, repr_max, "below")


def prediction(value: float, residual_max: float) -> StageCheck:
    return StageCheck("prediction_residual", "D5/Dcontext", value, residual_max, "below")


def planning(value: float, same_top_min: float) -> StageCheck:
    """Stage 3 as the paper aggregates it: the fraction of tasks whose clean winner stays rank 1."""
    return StageCheck("planner_preference", "same_top_fraction", value, same_top_min, "at_least")


def preference(value: float, regret_max: float) -> StageCheck:
    """Stage 3 per task: the clean winner's regret under degraded scores (median over tasks) at most ``regret_max``.

    Used where a check must mean something on one task (fuzzing, breaking points): rank 1 or not is decided by
    near-ties there, regret by how much worse the degraded planner finds the clean choice.
    """
    return StageCheck("planner_preference", "clean_winner_regret", value, regret_max, "at_most")


def outcome(value: float, dsr_lower_min: float, n: int) -> StageCheck:
    """Stage 4 on ``n`` paired tasks: undecidable when even no flips at all leaves the interval's lower end too low."""
    return StageCheck(
        "task_outcome", "dSR_ci_low", value, dsr_lower_min, "above", _outcome_undecidable(n, dsr_lower_min)
    )


MAX_TASKS = 100_000  # the search bound for "how many tasks would decide it"


def tasks_to_decide(dsr_lower_min: float) -> int | None:
    """The fewest paired tasks whose no-flip interval lies above ``dsr_lower_min`` (None: no count does)."""
    from .stats import tango_ci

    if dsr_lower_min >= 0 or tango_ci(0, 0, MAX_TASKS)[0] <= dsr_lower_min:
        return None  # with no flips the lower end is below 0 at every n
    lo, hi = 1, MAX_TASKS  # the no-flip lower end rises with n: bisect for the first n above the threshold
    while lo < hi:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if tango_ci(0, 0, mid)[0] > dsr_lower_min else (mid + 1, hi)
    return lo


def _outcome_undecidable(n: int, dsr_lower_min: float) -> str:
    from .stats import tango_ci

    best = tango_ci(0, 0, n)[0] if n > 0 else float("-inf")
    if best > dsr_lower_min:
        return ""
    need = tasks_to_decide(dsr_lower_min)
    more = (
        f"at least {need} tasks decide it" if need else "no task count decides it (the lower end is below 0 at any n)"
    )
    return (
        f"with {n} tasks even no flips gives a 95% lower end of {best:+.2f}, not above {dsr_lower_min:g}: "
        f"no outcome could pass; {more}"
    )


def recovery(value: float, recovery_min: float) -> StageCheck:
    return StageCheck("recovery", "toward_clean_fraction", value, recovery_min, "at_least")


STAGES = ("representation", "prediction", "planning")  # the internal stages, in order


def internal(values: dict, threshold: Callable[[str], float], per_task: bool = False) -> dict[str, StageCheck]:
    """The three internal stage checks on aggregated Stage 1-3 ``values`` (``stages.aggregate_internal``).

    ``threshold(key)`` gives the run's ``repr_max``, ``residual_max`` and ``same_top_min`` (``regret_max`` with
    ``per_task``: Stage 3 judged by the median clean-winner regret, as fuzzing and breaking points do).
    """
    stage3 = (
        preference(values["median_regret"], threshold("regret_max"))
        if per_task
        else planning(values["same_top_fraction"], threshold("same_top_min"))
    )
    return {
        "representation": representation(values["d_repr"], threshold("repr_max")),
        "prediction": prediction(values["residual"], threshold("residual_max")),
        "planning": stage3,
    }
