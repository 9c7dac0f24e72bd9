"""What bf16 rollouts change against fp32, on a whole task set: the first planning call of every task, clean.

    python scripts/precision_agreement.py [--wm dinowm] [--env scene-drawer] [--profile paper] [--tasks N]
                                          [--workers 2] [--out runs/precision-dinowm-scene-drawer.json]

Per task, with the task's own planning seed: the first action block of the clean plan in fp32 and in bf16
(their distance, relative to the fp32 block's norm), the fp32 winner's rank among the 300 iteration-0
candidates scored in bf16 (Stage 3's statistic, with bf16 in place of the degraded scores), and whether the
two precisions pick the same top candidate. Two yardsticks beside bf16, measured the same way against fp32:
fp32 summed in another order (the predictor run over the whole window, as in training: the same arithmetic,
differences of 1e-7) and fp32 with another planning seed (what CEM's sampling alone changes). Clean success
per precision comes from the closed-loop runs (``python -m pytest_wmrobust.closed_loop --precision fp32|bf16``).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import statistics

import numpy as np
import torch

_WORKER: dict = {}


VARIANTS = ("fp32", "bf16", "fp32-whole-window", "fp32-other-seed")


def _agent(spec: str, env_name: str, profile: str, variant: str):
    from pytest_wmrobust.closed_loop import Agent
    from pytest_wmrobust.planning import PROFILES

    agent = Agent.cem(spec, env_name, PROFILES[profile], "bf16" if variant == "bf16" else "fp32")
    if variant == "fp32-whole-window":
        agent.model.rollout = agent.model.reference_rollout  # type: ignore[attr-defined]
    return agent


def _one(args: tuple) -> dict:
    from pytest_wmrobust import tasks as tasks_mod

    spec, env_name, profile, index = args
    if not _WORKER:
        torch.set_num_threads(1)
        _WORKER.update(
            taskset=tasks_mod.load(env_name),
            agents={v: _agent(spec, env_name, profile, v) for v in VARIANTS if v != "fp32-other-seed"},
        )
    task = _WORKER["taskset"].tasks[index]
    out: dict = {"task": task.id}
    calls, scores = {}, {}
    for name in VARIANTS:
        agent = _WORKER["agents"]["fp32" if name == "fp32-other-seed" else name]
        goal = agent.goal(task)
        call = agent.first_call(task, None, 1 if name == "fp32-other-seed" else 0, goal)
        calls[name] = call
        context = agent.context(call.window)  # Stage 3 scores the fp32 run's candidates under every variant
        scores[name] = agent.planner.score(context, call.past_actions, goal, calls["fp32"].plan.candidates)
    a32 = calls["fp32"].plan.actions[0]
    winner = int(scores["fp32"].argmin())
    for name in VARIANTS[1:]:
        first = calls[name].plan.actions[0]
        out[name] = {"first_action_rel_diff": float(np.linalg.norm(first - a32) / np.linalg.norm(a32))}
        if name != "fp32-other-seed":  # the same model scores the same candidates: Stage 3 cannot differ
            out[name]["fp32_winner_rank"] = int((scores[name] < scores[name][winner]).sum()) + 1
            out[name]["same_top"] = bool(int(scores[name].argmin()) == winner)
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
    summary: dict = {"tasks": n}
    for name in VARIANTS[1:]:
        rows = [r[name] for r in results]
        summary[name] = {
            "first_action_rel_diff_median": statistics.median(r["first_action_rel_diff"] for r in rows),
            "first_action_rel_diff_max": max(r["first_action_rel_diff"] for r in rows),
        }
        if "same_top" in rows[0]:
            summary[name] |= {
                "same_top": sum(r["same_top"] for r in rows),
                "fp32_winner_rank_median": statistics.median(r["fp32_winner_rank"] for r in rows),
                "fp32_winner_rank_max": max(r["fp32_winner_rank"] for r in rows),
            }
    print(json.dumps(summary, indent=1))
    if args.out:
        write_text_atomic(args.out, json.dumps({"summary": summary, "per_task": results}, indent=1))


if __name__ == "__main__":
    main()
