"""The CEM planner: settings, seeding, the iteration-0 candidate set, and that it actually optimises."""

import numpy as np
import pytest
import torch

from pytest_wmrobust.planning import PROFILES, CEMPlanner, CEMSettings


class PointMass:
    """A toy world model for testing the planner alone: the latent is a 2-D position moved by actions."""

    name, history, frameskip, env_action_dim, digest = "point", 3, 1, 2, "toy"

    def encode(self, frames, proprio):
        return torch.as_tensor(proprio, dtype=torch.float32)

    def rollout(self, context, past_actions, actions):
        start = context[:, -1:].expand(actions.shape[0], -1, -1)
        return start + 0.1 * torch.cumsum(actions, 1)

    def distance(self, a, b):
        return (a - b).pow(2).mean(-1)

    def normalise_actions(self, x):
        return x

    def denormalise_actions(self, x):
        return x


SETTINGS = CEMSettings(samples=64, elites=8, iterations=12)


def setup(settings=SETTINGS):
    planner = CEMPlanner(PointMass(), settings)
    context = torch.zeros(1, 3, 2)
    goal = torch.tensor([[0.8, -0.5]])
    return planner, context, torch.zeros(1, 2, 2), goal


def test_paper_settings_are_the_default():
    assert CEMSettings().to_dict() == {
        "samples": 300,
        "elites": 30,
        "iterations": 30,
        "horizon": 5,
        "init_std": 1.0,
        "execute": 5,
    }
    assert PROFILES["paper"] == CEMSettings() and PROFILES["cpu"].iterations < 30


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"samples": 0}, "samples=0 must be positive"),
        ({"elites": 400}, "elites=400 exceeds samples=300"),
        ({"execute": 6}, "execute=6 exceeds horizon=5"),
    ],
)
def test_bad_settings_are_clear(kwargs, message):
    with pytest.raises(ValueError, match=message):
        CEMSettings(**kwargs)


def test_cem_reaches_the_goal_and_beats_iteration_zero():
    planner, context, past, goal = setup()
    plan = planner.plan(context, past, goal, seed=3)
    first = planner.score(context, past, goal, plan.candidates)
    assert plan.cost < 1e-3 < float(first.min())
    reached = planner.model.rollout(context, past, torch.as_tensor(plan.actions)[None])[0, -1]
    assert torch.allclose(reached, goal[0], atol=0.05)


def test_same_seed_same_plan_and_candidates():
    planner, context, past, goal = setup()
    a, b, c = (planner.plan(context, past, goal, seed=s) for s in (5, 5, 6))
    assert np.array_equal(a.actions, b.actions) and not np.array_equal(a.actions, c.actions)
    assert torch.equal(a.candidates, planner.candidates(5))
    assert planner.candidates(5).shape == (64, 5, 2) and torch.all(planner.candidates(5)[0] == 0)


def test_score_ranks_candidates_by_distance_to_goal():
    planner, context, past, goal = setup()
    cand = torch.zeros(3, 5, 2)
    cand[1, :, 0], cand[2, :, 0] = 1.6, 0.8  # candidate 1 ends at x = 0.8 (the goal), candidate 2 at 0.4
    costs = planner.score(context, past, goal, cand)
    assert costs.shape == (3,) and int(costs.argmin()) == 1 and costs[2] < costs[0]


def test_cuda_star_spreads_workers_over_devices():
    from pytest_wmrobust.session import worker_device

    assert worker_device("cpu", "gw3", 1) == "cpu" and worker_device("cuda:1", "gw0", 4) == "cuda:1"
    assert [worker_device("cuda:*", f"gw{i}", 2) for i in range(4)] == ["cuda:0", "cuda:1", "cuda:0", "cuda:1"]
    assert worker_device("cuda:*", None, 2) == "cuda:0"
    with pytest.raises(ValueError, match="no cuda devices are visible"):
        worker_device("cuda:*", "gw0", 0)
