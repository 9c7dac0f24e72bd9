"""DINO-WM's CEM planner over a world model's latent rollouts (method section 4).

Per planning call: sample ``samples`` action sequences of ``horizon`` blocks
from N(mu, sigma) (mu = 0, sigma = 1 at iteration 0, in normalised action
space; the first candidate is mu itself), roll all out in one batch, keep the
``elites`` cheapest by latent distance of the last prediction to the goal, refit
mu and sigma, repeat ``iterations`` times; the plan is the final mu. No
simulator feedback during planning. Sampling is seeded per call, so clean and
degraded runs of a task draw the same candidates.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import torch

from .wm import WorldModel


@dataclass(frozen=True)
class CEMSettings:
    """CEM and MPC settings; the defaults are the paper's (DINO-WM's)."""

    samples: int = 300
    elites: int = 30
    iterations: int = 30
    horizon: int = 5
    init_std: float = 1.0
    execute: int = 5  # model steps executed before replanning

    def __post_init__(self) -> None:
        for key, value in asdict(self).items():
            if value <= 0:
                raise ValueError(f"CEM setting {key}={value!r} must be positive")
        if self.elites > self.samples:
            raise ValueError(f"CEM elites={self.elites} exceeds samples={self.samples}")
        if self.execute > self.horizon:
            raise ValueError(f"CEM execute={self.execute} exceeds horizon={self.horizon}")

    def to_dict(self) -> dict:
        return asdict(self)


PROFILES: dict[str, CEMSettings] = {
    "paper": CEMSettings(),
    "cpu": CEMSettings(iterations=10),  # a third of the search, for CPU-only quick runs
    "smoke": CEMSettings(samples=32, elites=4, iterations=2),  # plumbing tests only: numbers mean nothing
}


@dataclass(frozen=True)
class Plan:
    """A planning call's result: the selected normalised block sequence and its cost."""

    actions: np.ndarray  # (horizon, A)
    cost: float
    candidates: torch.Tensor  # the iteration-0 candidate set (samples, horizon, A)


@runtime_checkable
class Planner(Protocol):
    """What the closed loop and Stages 1-3 need from a planner; CEM (:class:`CEMPlanner`) is the paper's.

    ``plan`` returns the action blocks to execute and the fixed candidate set Stage 3 ranks (``Plan.candidates``,
    the same for a clean and a degraded call of one seed); ``score`` gives each candidate's cost from a context.
    A user's planner is named with ``--wm-planner=package.module:factory``, ``factory(model, settings)`` getting
    the world model and the ``--wm-profile``'s :class:`CEMSettings` (horizon, samples, execute, ...).
    """

    execute: int  # model steps executed before replanning

    def describe(self) -> dict:
        """Its settings, recorded in reports and compared by the release gate."""
        ...

    def plan(self, context: torch.Tensor, past_actions: torch.Tensor, goal: torch.Tensor, seed: int) -> Plan: ...

    def score(
        self, context: torch.Tensor, past_actions: torch.Tensor, goal: torch.Tensor, candidates: torch.Tensor
    ) -> torch.Tensor: ...


class CEMPlanner:
    """Cross-entropy-method planner for any :class:`~pytest_wmrobust.wm.WorldModel`."""

    def __init__(self, model: WorldModel, settings: CEMSettings = CEMSettings()) -> None:
        self.model = model
        self.settings = settings
        self.block = model.frameskip * model.env_action_dim
        self.execute = settings.execute

    def describe(self) -> dict:
        """The CEM settings (the report's ``planner``)."""
        return self.settings.to_dict()

    def candidates(self, seed: int) -> torch.Tensor:
        """The iteration-0 candidate set of the call seeded by ``seed`` (Stage 3 scores these)."""
        return self._initial(self._generator(seed))

    def score(
        self, context: torch.Tensor, past_actions: torch.Tensor, goal: torch.Tensor, candidates: torch.Tensor
    ) -> torch.Tensor:
        """Cost of each candidate sequence from ``context`` (1, T, L) to ``goal`` (1, 1, L) or (1, L).

        Candidates are drawn on the CPU (the same on every device) and moved to the model's device here.
        """
        device = context.device
        predicted = self.model.rollout(context, past_actions.to(device), candidates.to(device))
        return self.model.distance(predicted[:, -1], goal.reshape(1, -1).to(device)).cpu()

    def plan(self, context: torch.Tensor, past_actions: torch.Tensor, goal: torch.Tensor, seed: int) -> Plan:
        """Run CEM from ``context`` toward ``goal``; deterministic for a given ``seed``."""
        s = self.settings
        gen = self._generator(seed)
        first = cand = self._initial(gen)
        for it in range(s.iterations):
            costs = self.score(context, past_actions, goal, cand)
            elite = torch.topk(costs, s.elites, largest=False).indices
            mu, sigma = cand[elite].mean(0), cand[elite].std(0)
            if it + 1 < s.iterations:  # the next iteration's candidates, around this one's elites
                cand = torch.randn(s.samples, s.horizon, self.block, generator=gen) * sigma + mu
                cand[0] = mu
        return Plan(actions=mu.numpy().copy(), cost=float(costs[elite[0]]), candidates=first)

    @staticmethod
    def _generator(seed: int) -> torch.Generator:
        return torch.Generator().manual_seed(int(seed) % (2**63))

    def _initial(self, gen: torch.Generator) -> torch.Tensor:
        s = self.settings
        cand = torch.randn(s.samples, s.horizon, self.block, generator=gen) * s.init_std
        cand[0] = 0.0  # the iteration-0 mean
        return cand


def make_planner(spec: str, model: WorldModel, settings: CEMSettings) -> Planner:
    """The planner ``--wm-planner=spec`` names: ``cem`` (the paper's), or ``package.module:factory``."""
    if spec == "cem":
        return CEMPlanner(model, settings)
    import importlib

    module_name, _, name = spec.partition(":")
    try:
        factory = getattr(importlib.import_module(module_name), name)
    except (ImportError, AttributeError) as err:
        raise ValueError(f"--wm-planner={spec}: cannot load it: {err}") from None
    planner = factory(model, settings)
    if not isinstance(planner, Planner):
        raise ValueError(
            f"--wm-planner={spec}: the factory returned {type(planner).__name__}, which lacks the Planner protocol's "
            "execute, describe, plan or score"
        )
    return planner
