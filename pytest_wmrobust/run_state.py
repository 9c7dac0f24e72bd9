"""Where an active run keeps its objects on the pytest config, and the stash keys tests use."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import pytest

from .settings import RunSettings
from .thresholds import Thresholds


@dataclass
class RunState:
    """One per process: the settings, the thresholds and the lazily built session."""

    settings: RunSettings
    thresholds: Thresholds
    gate: tuple | None = None  # (baseline report, rules) when --wm-compare is given

    @cached_property
    def session(self):  # noqa: ANN201 - session.WmSession (imports torch and mujoco on first use)
        from .session import WmSession

        return WmSession(self.settings, self.settings.cache)


class _Keys:
    state = pytest.StashKey[RunState]()
    checks = pytest.StashKey[dict]()
    findings = pytest.StashKey[list]()  # (section, payload) pairs for the report: fuzz failures, breaking points


RUN = _Keys()
