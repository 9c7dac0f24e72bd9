"""Is it the model or the search? The oracle's own actions scored by the model, beside the plan CEM picks.

    python scripts/oracle_cost.py --wm dinowm --env scene-drawer [--tasks 8]

For the first failed tasks of the shipped model's clean evaluation
(``models/<wm>/evaluations/<env>-paper.json``): at the start state, the
oracle's 20 actions (which reach the goal exactly) against CEM's plan, both
under the model, (a) at 4 blocks (20 env steps, where the oracle reaches the
goal) and (b) at 5 blocks (the planner's own cost; the oracle then holds still,
keeping its gripper command). If the oracle wins (a) but loses (b), the search
is not the limit: the model's prediction of the last block is.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from pytest_wmrobust import envs, tasks
from pytest_wmrobust.closed_loop import Agent
from pytest_wmrobust.planning import PROFILES, CEMPlanner
from pytest_wmrobust.wm import load_model

MODELS = Path(__file__).resolve().parents[1] / "models"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--wm", required=True)
    parser.add_argument("--env", required=True)
    parser.add_argument("--tasks", type=int, default=8)
    args = parser.parse_args()
    torch.set_num_threads(1)
    results = json.loads((MODELS / args.wm / "evaluations" / f"{args.env}-paper.json").read_text())["results"]
    env, taskset, model = envs.make(args.env), tasks.load(args.env), load_model(args.wm, args.env)
    agent = Agent(env, model, CEMPlanner(model, PROFILES["paper"]))
    wins = {"4 blocks": 0, "5 blocks": 0}
    failed = [i for i, r in enumerate(results) if not r["success"]][: args.tasks]
    for i in failed:
        task = taskset.tasks[i]
        goal = agent.goal(task)
        stream, log = agent.start(task, None, 0)
        window = stream.planning_window()
        ctx, past = agent.context(window), agent.past_actions(window, log)
        oracle = np.zeros((25, model.env_action_dim), np.float32)
        oracle[:20] = task.oracle_actions[:20]
        oracle[20:, -1] = task.oracle_actions[19, -1]  # hold still, keeping the gripper command
        blocks = torch.from_numpy(model.normalise_actions(oracle.reshape(5, -1)))[None]
        plan = torch.as_tensor(agent.planner.plan(ctx, past, goal, 0).actions)[None]
        row = []
        for label, h in (("4 blocks", 4), ("5 blocks", 5)):
            o, p = (
                float(model.distance(model.rollout(ctx, past, s[:, :h])[:, -1], goal).mean()) for s in (blocks, plan)
            )
            wins[label] += o < p
            row.append(f"{label}: oracle {o:.4f} vs plan {p:.4f}")
        print(f"{task.id} ({task.direction}): " + "; ".join(row), flush=True)
    print(
        f"{args.wm} on {args.env}, {len(failed)} failed tasks: the oracle's actions cost less than CEM's plan in "
        f"{wins['4 blocks']} at 4 blocks and {wins['5 blocks']} at 5 blocks (the planner's cost)"
    )


if __name__ == "__main__":
    main()
