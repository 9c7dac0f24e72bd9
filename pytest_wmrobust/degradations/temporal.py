"""The history-level conditions: frame loss, substitution of one entry, fixed delay.

They act on whole observation records (frame and proprioception together), by
choosing *which* record fills each history entry; pixels are never touched.
Two hooks express all five: ``delivered(t)``, the record the sensor hands over at
env step ``t``, and ``substitute(entries, call)``, a rewrite of the window a
planning call consumes. ``kind`` names the corruption for exposure reports.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from .condition import Condition
from .params import Param

_BLOCK = 256  # frame-loss draws are made in fixed blocks, so the draw for t never depends on call order


class TemporalEpisode:
    """Per-episode state of a temporal condition (identity unless a subclass says otherwise)."""

    kind: ClassVar[str] = ""

    def __init__(self, condition: Condition | None, seed: int) -> None:
        self.condition = condition  # also a visual condition, or None, for the identity episode
        self._seed = seed

    @property
    def params(self) -> dict[str, Any]:
        """The condition's parameters (none for the identity episode)."""
        return self.condition.params if self.condition is not None else {}

    def delivered(self, t: int) -> int:
        """Index of the record the sensor delivers at env step ``t``."""
        return t

    def substitute(self, entries: tuple[int, ...], call: int) -> tuple[int, ...]:
        """The record indices of a window after this condition's substitution (planning call ``call``)."""
        return entries


class TemporalCondition(Condition):
    """A condition that rewrites which observation records reach the planner."""

    family: ClassVar[str] = "temporal"

    @property
    def parts(self) -> tuple[None, TemporalCondition]:
        return None, self

    episode_type: ClassVar[type[TemporalEpisode]] = TemporalEpisode

    def episode(self, seed: int, frame_shape: tuple[int, int, int] | None = None) -> TemporalEpisode:
        """Per-episode state drawn from ``seed`` (``frame_shape`` is accepted for symmetry and unused)."""
        return self.episode_type(self, int(seed))


class FrameLossEpisode(TemporalEpisode):
    kind = "dropped"

    def __init__(self, condition: Condition, seed: int) -> None:
        super().__init__(condition, seed)
        self._last_delivered = np.zeros(0, np.int64)

    def delivered(self, t: int) -> int:
        while t >= len(self._last_delivered):
            self._extend()
        return int(self._last_delivered[t])

    def dropped(self, t: int) -> bool:
        """Whether the new frame of env step ``t`` was lost (frame 0 never is)."""
        return self.delivered(t) != t

    def _extend(self) -> None:
        block = len(self._last_delivered) // _BLOCK
        lost = np.random.default_rng([self._seed, block]).random(_BLOCK) < self.params["p"]
        start = len(self._last_delivered)
        steps = np.arange(start, start + _BLOCK)
        if start == 0:
            lost[0] = False
        previous = self._last_delivered[-1] if start else 0
        kept = np.where(lost, -1, steps)
        self._last_delivered = np.concatenate([self._last_delivered, np.maximum.accumulate(np.maximum(kept, previous))])


class FrameLoss(TemporalCondition):
    """Each new frame (t >= 1) is lost with probability ``p``; the sensor repeats the last delivered one."""

    specs = (Param("p", 0.40, 0.0, 1.0, neutral=0.0, doc="probability a new frame is lost; 0 is the identity"),)
    episode_type = FrameLossEpisode


class _SubstitutionEpisode(TemporalEpisode):
    kind = "substituted"
    position: int  # the window entry to overwrite, counted from the oldest (0)

    def substitute(self, entries: tuple[int, ...], call: int) -> tuple[int, ...]:
        position = self._position(len(entries))
        p = self.params["p"]
        if p == 0.0 or (p < 1.0 and np.random.default_rng([self._seed, call]).random() >= p):
            return entries
        out = list(entries)
        out[position] = entries[position - 1]
        return tuple(out)

    def _position(self, history: int) -> int:
        raise NotImplementedError


class SubstitutionPriorEpisode(_SubstitutionEpisode):
    def _position(self, history: int) -> int:
        position = self.params["position"]
        if not 1 <= position <= history - 2:
            raise ValueError(
                f"substitution_prior: parameter 'position'={position} needs 1 <= position <= history - 2 "
                f"(a prior entry that has an older neighbour); history is {history}"
            )
        return position


class SubstitutionCurrentEpisode(_SubstitutionEpisode):
    def _position(self, history: int) -> int:
        if history < 2:
            raise ValueError(f"substitution_current needs a history of at least 2 entries, got {history}")
        return history - 1


class SubstitutionPrior(TemporalCondition):
    """[A, B, C] -> [A, A, C]: a prior history entry is replaced by the one before it."""

    specs = (
        Param(
            "position", 1, 1, 62, neutral=1, doc="window entry replaced, 0 = oldest; at most history - 2", integer=True
        ),
        Param("p", 1.0, 0.0, 1.0, neutral=0.0, doc="probability a planning call's window is substituted"),
    )
    episode_type = SubstitutionPriorEpisode


class SubstitutionCurrent(TemporalCondition):
    """[A, B, C] -> [A, B, B]: the latest entry is replaced by the previous one."""

    specs = (Param("p", 1.0, 0.0, 1.0, neutral=0.0, doc="probability a planning call's window is substituted"),)
    episode_type = SubstitutionCurrentEpisode


class DelayEpisode(TemporalEpisode):
    kind = "stale"

    def delivered(self, t: int) -> int:
        return max(0, t - self.params["steps"])


class Delay(TemporalCondition):
    """The sensor frame at env step t is f_max(0, t - steps), with its proprioception; Table 1 has two settings."""

    episode_type = DelayEpisode


def _steps(default: int) -> tuple[Param, ...]:
    return (Param("steps", default, 0, 200, neutral=0, doc="delay in env steps; 0 is the identity", integer=True),)


class Delay5(Delay):
    """delay_5: five env steps by default."""

    specs = _steps(5)


class Delay10(Delay):
    """delay_10: ten env steps by default."""

    specs = _steps(10)
