"""Where an active run keeps its objects on the pytest config, and the stash keys tests use."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import pytest

from .settings import RunSettings
from .thresholds import Thresholds

if TYPE_CHECKING:  # the session imports torch and mujoco on first use; the plugin's start-up must not
    from .gate import Rule
    from .session import WmSession


@dataclass
class RunState:
    """One per process: the settings, the thresholds and the lazily built session."""

    settings: RunSettings
    thresholds: Thresholds
    gate: tuple[dict, list[Rule]] | None = None  # (baseline report, rules) when --wm-compare is given
    drift: dict | None = None  # start frames that render differently from the task set's digests (--wm-allow-drift)

    sessions: dict[str, WmSession] = field(default_factory=dict)
    progress: Callable[[dict], None] | None = None  # where finished episodes are announced (``live``)

    def session_for(self, model: str) -> WmSession:
        """The session of ``model`` (one of ``settings.models``), built on first use."""
        if model not in self.sessions:
            from .session import WmSession

            self.sessions[model] = WmSession(self.settings, self.settings.cache_dir, model, self.progress)
        return self.sessions[model]

    @property
    def session(self) -> WmSession:
        """The primary model's session."""
        return self.session_for(self.settings.wm)

    def result_key(self, model: str, condition: str) -> str:
        """A condition's result's name in the report: ``condition``, or ``model/condition`` with several models."""
        return condition if len(self.settings.models) == 1 else f"{model}/{condition}"


class _Keys:
    state = pytest.StashKey[RunState]()
    checks = pytest.StashKey[dict]()
    findings = pytest.StashKey[list]()  # (section, payload) pairs for the report: fuzz failures, breaking points


RUN = _Keys()
