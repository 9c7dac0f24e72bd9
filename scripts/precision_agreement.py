"""What bf16 rollouts change against fp32, on a whole task set: the first planning call of every task, clean.

    python scripts/precision_agreement.py [--wm dinowm] [--env scene-drawer] [--profile paper] [--tasks N]
                                          [--workers 2] [--out runs/precision-dinowm-scene-drawer.json]

Per task, with the task's own planning seed: the first action block of the clean plan in fp32 and in bf16
(their distance, relative to the fp32 block's norm), the fp32 winner's rank among the 300 iteration-0
candidates scored in bf16 (Stage 3's statistic, with bf16 in place of the degraded scores), and whether the
two precisions pick the same top candidate. Clean success per precision comes from the closed-loop runs
(``python -m pytest_wmrobust.closed_loop --precision fp32|bf16``).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import statistics

import numpy as np
import torch

_WORKER: dict = {}


def _agent(spec: str, env_name: str, profile: str, precision_name: str):
    from pytest_wmrobust import envs, precision
    from pytest_wmrobust.closed_loop import Agent
    from pytest_wmrobust.planning import PROFILES, CEMPlanner
    from pytest_wmrobust.wm import load_model

    model = load_model(spec, env_name)
    precision.apply(model, precision_name)
    return Agent(envs.make(env_name), model, CEMPlanner(model, PROFILES[profile]))


def _one(args: tuple) -> dict:
    from pytest_wmrobust import tasks as tasks_mod

    spec, env_name, profile, index = args
    if not _WORKER:
        torch.set_num_threads(1)
        _WORKER.update(
            taskset=tasks_mod.load(env_name),
            agents={p: _agent(spec, env_name, profile, p) for p in ("fp32", "bf16")},
        )
    task = _WORKER["taskset"].tasks[index]
    out: dict = {"task": task.id}
    calls, scores = {}, {}
    for name, agent in _WORKER["agents"].items():
        goal = agent.goal(task)
        call = agent.first_call(task, None, 0, goal)
        calls[name] = call
        context = agent.context(call.window)
        scores[name] = agent.planner.score(context, call.past_actions, goal, call.plan.candidates)
    a32, a16 = calls["fp32"].plan.actions[0], calls["bf16"].plan.actions[0]
    out["first_action_rel_diff"] = float(np.linalg.norm(a16 - a32) / np.linalg.norm(a32))
    winner = int(scores["fp32"].argmin())
    out["fp32_winner_rank_in_bf16"] = int((scores["bf16"] < scores["bf16"][winner]).sum()) + 1
    out["same_top"] = bool(int(scores["bf16"].argmin()) == winner)
    return out


def main() -> None:
    from pytest_wmrobust import tasks as tasks_mod
    from pytest_wmrobust.atomic import write_text_atomic
    from pytest_wmrobust.progress import Progress

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--wm", default="dinowm")
    parser.add_argument("--env", default="scene-drawer")
    parser.add_argument("--profile", default="paper")
    parser.add_argument("--tasks", type=int, default=None)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    n = min(args.tasks or 10**9, len(tasks_mod.load(args.env)))
    results = []
    with (
        Progress(n, "tasks", f"fp32 vs bf16, {args.wm} on {args.env}") as bar,
        mp.get_context("spawn").Pool(args.workers) as pool,
    ):
        for r in pool.imap(_one, [(args.wm, args.env, args.profile, i) for i in range(n)]):
            results.append(r)
            bar.update(1)
    summary = {
        "tasks": n,
        "first_action_rel_diff_median": statistics.median(r["first_action_rel_diff"] for r in results),
        "first_action_rel_diff_max": max(r["first_action_rel_diff"] for r in results),
        "same_top": sum(r["same_top"] for r in results),
        "fp32_winner_rank_in_bf16_median": statistics.median(r["fp32_winner_rank_in_bf16"] for r in results),
        "fp32_winner_rank_in_bf16_max": max(r["fp32_winner_rank_in_bf16"] for r in results),
    }
    print(json.dumps(summary, indent=1))
    if args.out:
        write_text_atomic(args.out, json.dumps({"summary": summary, "per_task": results}, indent=1))


if __name__ == "__main__":
    main()
