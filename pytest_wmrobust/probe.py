"""Stages 1-3 for any condition parameters on any task: the first planning call only, no closed loop.

Fuzzing and breaking-point search evaluate many parameter settings; each
costs one planning call per task (Stage 1 alone costs two encodings). Results
are memoised by (condition, parameters, task), and a budget bounds how many
distinct settings one search may ask for (shrinking included). Memoised ones
count too: where a search stops must not depend on what this process happened
to evaluate before (which tests xdist sent it), or the reported failure would.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from . import degradations, stages

if TYPE_CHECKING:
    from .session import WmSession


class BudgetExhausted(RuntimeError):
    """The search has spent its evaluation budget; callers stop or discard the candidate."""


def _key(name: str, params: dict[str, Any], task: int) -> tuple:
    return name, tuple(sorted(params.items())), task


class Probe:
    """Memoised first-call stages of a :class:`~.session.WmSession`'s model and tasks."""

    def __init__(self, session: WmSession, budget: int | None = None) -> None:
        self.session, self.budget = session, budget
        self._asked: set[tuple] = set()  # the settings this search has asked for since ``allow``
        self._internal: dict[tuple, stages.InternalStages] = {}
        self._shift: dict[tuple, float] = {}

    def allow(self, evaluations: int | None) -> None:
        """Start a search that may ask for ``evaluations`` distinct settings, memoised or not (None: no bound)."""
        self.budget, self._asked = evaluations, set()

    def _charge(self, key: tuple) -> None:
        if key in self._asked:
            return
        if self.budget is not None and len(self._asked) >= self.budget:
            raise BudgetExhausted(f"evaluation budget of {self.budget} spent")
        self._asked.add(key)

    def internal(self, name: str, params: dict[str, Any], task: int) -> stages.InternalStages:
        """Stages 1-3 of condition ``name`` with ``params`` on the run's task number ``task``."""
        key = _key(name, params, task)
        self._charge(key)
        if key not in self._internal:
            s, t = self.session, self.session.tasks[task]
            call = s.agent.first_call(t, degradations.make(name, **params), s.settings.seed, s.goal(t))
            self._internal[key] = stages.internal_stages(s.agent, call, s.goal(t), s.d_step)
        return self._internal[key]

    def representation(self, name: str, params: dict[str, Any], task: int) -> float:
        """Stage 1 alone (D_repr, no planning): two encodings of the first window."""
        key = _key(name, params, task)
        self._charge(key)
        if key in self._internal:
            return self._internal[key].d_repr
        if key not in self._shift:
            s, t = self.session, self.session.tasks[task]
            stream, _ = s.agent.start(t, degradations.make(name, **params), s.settings.seed)
            clean, degraded = s.agent.context(stream.clean_window()), s.agent.context(stream.planning_window())
            self._shift[key] = stages.window_distance(s.agent.model, clean, degraded) / s.d_step
        return self._shift[key]

    def aggregate(self, name: str, params: dict[str, Any]) -> dict:
        """Condition-level Stages 1-3 over every task of the run (as the sensing suite reports them)."""
        return stages.aggregate_internal([self.internal(name, params, i) for i in range(len(self.session.tasks))])
