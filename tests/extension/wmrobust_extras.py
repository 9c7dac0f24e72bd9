"""A third-party package for the extension tests: one condition and one model, added by name.

Installed for a test by writing a ``dist-info`` folder whose ``entry_points.txt`` names them (see
``tests/test_extension.py``); nothing in the plugin imports it otherwise.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from pytest_wmrobust.degradations import Param, VisualCondition


class Invert(VisualCondition):
    """A user's visual condition: blend each frame with its negative by ``amount``."""

    specs = (Param("amount", 1.0, 0.0, 1.0, neutral=0.0, doc="weight of the inverted frame"),)

    def _build(self, seed: int, shape: tuple[int, int, int]):
        amount = self.params["amount"]
        if amount == 0:
            return None
        return lambda frame, t: np.round(frame * (1 - amount) + (255 - frame) * amount).astype(np.uint8)


def small_dinowm(env: str, checkpoint=None, device: str = "cpu"):
    """A user's model factory: the shipped DINO-WM loader, on the weights ``WMROBUST_TEST_CHECKPOINT`` names."""
    from pytest_wmrobust.models.dinowm import load

    return load(env, checkpoint or Path(os.environ["WMROBUST_TEST_CHECKPOINT"]), device)


class RandomShooting:
    """A user's planner: one round of ``samples`` random sequences, the cheapest wins (no refinement)."""

    def __init__(self, model, settings) -> None:
        self.model, self.settings, self.execute = model, settings, settings.execute
        self.block = model.frameskip * model.env_action_dim

    def describe(self) -> dict:
        return {"name": "random-shooting", "samples": self.settings.samples, "horizon": self.settings.horizon}

    def score(self, context, past_actions, goal, candidates):
        predicted = self.model.rollout(context, past_actions, candidates)
        return self.model.distance(predicted[:, -1], goal.reshape(1, -1))

    def plan(self, context, past_actions, goal, seed):
        import torch

        from pytest_wmrobust.planning import Plan

        gen = torch.Generator().manual_seed(int(seed) % (2**63))
        candidates = torch.randn(self.settings.samples, self.settings.horizon, self.block, generator=gen)
        costs = self.score(context, past_actions, goal, candidates)
        best = int(costs.argmin())
        return Plan(actions=candidates[best].numpy().copy(), cost=float(costs[best]), candidates=candidates)


def not_a_planner(model, settings):
    return object()
