"""The sensing stream: camera frames in, the history window the planner consumes out.

Method section 1: at env step t the clean window is [f_{t-10}, f_{t-5}, f_t]
(spacing = frameskip, indices clamped at 0). A visual condition degrades the
pixels of each record; a temporal condition chooses which record fills each
entry. The stream also keeps the exposure ledger: which consumed windows
carried stale, dropped or substituted entries, and whether the latest did.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .degradations import Condition
from .degradations.frames import check_frame
from .degradations.temporal import TemporalEpisode
from .degradations.visual import VisualEpisode
from .seeding import stable_seed


@dataclass(frozen=True)
class Window:
    """One history window: ``frames`` (history, H, W, 3) uint8, oldest first, and its provenance."""

    frames: np.ndarray
    proprio: np.ndarray | None  # (history, P) float32 when proprioception was pushed
    step: int  # env step at which the window is consumed
    indices: tuple[int, ...]  # record (env step) each entry shows
    clean_indices: tuple[int, ...]  # record each entry would show under clean sensing

    @property
    def corrupted(self) -> tuple[bool, ...]:
        """Per entry: does it show another record than clean sensing would?"""
        return tuple(i != c for i, c in zip(self.indices, self.clean_indices, strict=True))


@dataclass
class Exposure:
    """What the planner actually consumed under a temporal condition (method section 5)."""

    kind: str  # "stale", "dropped", "substituted", or "" for conditions that never rewrite history
    calls: int = 0  # planning calls (windows consumed)
    calls_exposed: int = 0  # calls whose window had at least one corrupted entry
    calls_latest: int = 0  # calls whose latest entry was corrupted
    entries_corrupted: int = 0  # corrupted entries over all consumed windows
    first_call_exposed: bool = False
    windows: list[tuple[int, tuple[int, ...], tuple[int, ...]]] = field(default_factory=list)  # (step, indices, clean)

    @property
    def exposed(self) -> bool:
        """Did any corrupted record enter a window the planner consumed?"""
        return self.calls_exposed > 0

    @property
    def latest_exposed(self) -> bool:
        """Was the latest entry itself corrupted in any consumed window?"""
        return self.calls_latest > 0

    def to_dict(self) -> dict[str, object]:
        """JSON-ready summary (without the per-window ledger)."""
        return {
            "kind": self.kind,
            "calls": self.calls,
            "calls_exposed": self.calls_exposed,
            "calls_latest": self.calls_latest,
            "entries_corrupted": self.entries_corrupted,
            "exposed": self.exposed,
            "latest_exposed": self.latest_exposed,
            "first_call_exposed": self.first_call_exposed,
        }


class SensingStream:
    """Feeds a planner the history windows it would see under ``condition`` (``None`` = clean)."""

    def __init__(
        self,
        condition: Condition | None,
        seed: int,
        history: int = 3,
        frameskip: int = 5,
        task_id: int | str = 0,
    ) -> None:
        if condition is not None and not isinstance(condition, Condition):
            raise ValueError(f"condition must be a Condition from degradations.make() or None, got {condition!r}")
        for label, value in (("history", history), ("frameskip", frameskip)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{label} must be an integer >= 1, got {value!r}")
        if isinstance(task_id, bool) or not isinstance(task_id, (int, str)):
            raise ValueError(f"task_id must be an int or a str (it keys the condition's randomness), got {task_id!r}")
        self.condition = condition
        self.history = history
        self.frameskip = frameskip
        name = condition.name if condition is not None else "clean"
        self.seed = stable_seed(int(seed), name, task_id)
        self._visual: VisualEpisode | None = None
        self._visual_part, temporal = (None, None) if condition is None else condition.parts
        self._temporal: TemporalEpisode = TemporalEpisode(condition, self.seed)  # identity
        if temporal is not None:
            self._temporal = temporal.episode(self.seed)
            self._temporal.substitute((0,) * history, 0)  # validates history-dependent parameters now
        self._frames: list[np.ndarray] = []
        self._sensed: dict[int, np.ndarray] = {}  # visually degraded frames, made on first use
        self._proprio: list[np.ndarray] = []
        self._exposure = Exposure(kind=self._temporal.kind)
        self.start = 0  # record index of the episode's start state (t = 0 of a visual condition's timeline)

    @property
    def t(self) -> int:
        """Env step of the latest pushed frame (-1 before the first push)."""
        return len(self._frames) - 1

    def push(self, frame: np.ndarray, proprio: np.ndarray | None = None) -> None:
        """Record the camera frame (and proprioception) of the next env step."""
        shape = self._frames[0].shape if self._frames else None
        check_frame(frame, shape)
        if (proprio is None) != (not self._proprio) and self._frames:
            raise ValueError("push proprio at every step or at none")
        if self._visual is None and self._visual_part is not None:
            self._visual = self._visual_part.episode(self.seed, frame.shape)
        self._frames.append(frame.copy())
        if proprio is not None:
            self._proprio.append(np.asarray(proprio, np.float32).copy())

    def prefill(self, frames: np.ndarray, proprio: np.ndarray | None = None) -> None:
        """Push a pre-roll (T, H, W, 3) ending at the start state, so the first window already carries history.

        The last pre-roll frame becomes the episode's start (t = 0): a visual condition's events, such as
        transient occlusion's segments, are timed from it, and the frames before it are never occluded.
        """
        if len(frames) == 0:
            raise ValueError("prefill needs at least one frame (the start state's)")
        if proprio is not None and len(proprio) != len(frames):
            raise ValueError(
                f"prefill: {len(frames)} frames but {len(proprio)} proprioception rows; give one row per frame"
            )
        for i, frame in enumerate(frames):
            self.push(frame, None if proprio is None else proprio[i])
        self.start = self.t

    def clean_indices(self, t: int | None = None) -> tuple[int, ...]:
        """Record indices of the clean window at env step ``t`` (default: now)."""
        t = self.t if t is None else t
        return tuple(max(0, t - (self.history - 1 - k) * self.frameskip) for k in range(self.history))

    def planning_window(self) -> Window:
        """The window a planning call consumes now: counted as one call in ``exposure()`` (``clean_window`` is not)."""
        window = self._build(degraded=True)
        ledger = self._exposure
        corrupted = window.corrupted
        if ledger.calls == 0:
            ledger.first_call_exposed = any(corrupted)
        ledger.calls += 1
        ledger.calls_exposed += any(corrupted)
        ledger.calls_latest += corrupted[-1]
        ledger.entries_corrupted += sum(corrupted)
        ledger.windows.append((window.step, window.indices, window.clean_indices))
        return window

    def clean_window(self) -> Window:
        """The clean window at the same env step (for paired measurement; not a planning call)."""
        return self._build(degraded=False)

    def exposure(self) -> Exposure:
        """The exposure ledger of the windows consumed so far."""
        return self._exposure

    def _build(self, degraded: bool) -> Window:
        if not self._frames:
            raise RuntimeError("the stream is empty: push a frame (or prefill a pre-roll) before asking for a window")
        clean = self.clean_indices()
        indices = clean
        if degraded:
            indices = tuple(self._temporal.delivered(i) for i in clean)
            indices = self._temporal.substitute(indices, self._exposure.calls)
        frames = np.stack([self._sensed_frame(i) if degraded else self._frames[i] for i in indices])
        proprio = np.stack([self._proprio[i] for i in indices]) if self._proprio else None
        return Window(frames=frames, proprio=proprio, step=self.t, indices=indices, clean_indices=clean)

    def _sensed_frame(self, i: int) -> np.ndarray:
        if self._visual is None:
            return self._frames[i]
        if i not in self._sensed:
            self._sensed[i] = self._visual.apply(self._frames[i], i - self.start)
        return self._sensed[i]
