"""One task, closed loop: the env renders, the stream senses, the model encodes, CEM plans, the env acts.

The pre-roll is re-rendered from its stored states and fills the stream, so the
first window already carries history (clean or degraded). The goal frame is
always clean. Each planning call executes ``execute`` model steps (each
``frameskip`` env actions), then re-observes; the episode ends at success or
when the task set's budget runs out. Clean and degraded runs of a task use the
same planning seeds, so they differ only in sensing.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import torch

from .degradations import Condition
from .planning import CEMPlanner, CEMSettings, Plan, Planner
from .recordings import RecordedStart
from .seeding import stable_seed
from .sensing import SensingStream, Window
from .tasks import Task, TaskSet
from .wm import WorldModel

if TYPE_CHECKING:
    from .envs.manip_env import ManipEnv
    from .envs.state import EnvState


@dataclass
class FirstCall:
    """What Stages 1-3 need from the first planning call at the start state."""

    window: Window
    clean_window: Window
    past_actions: torch.Tensor  # (1, T-1, A) normalised
    plan: Plan
    seed: int

    @property
    def window_clean(self) -> bool:
        """Did the planner consume exactly the clean window's frames (nothing corrupted reached it)?"""
        return bool(np.array_equal(self.window.frames, self.clean_window.frames))


@dataclass
class Episode:
    """Outcome of one closed-loop episode."""

    task: str
    condition: str
    success: bool
    success_step: int | None
    terminal_error_mm: float
    steps: int
    plans: int
    plan_seconds: list[float] = field(default_factory=list)
    exposure: dict = field(default_factory=dict)
    first_call: FirstCall | None = None

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in RECORD} | {"plan_seconds": self.plan_seconds, "exposure": self.exposure}

    @staticmethod
    def is_record(d: dict) -> bool:
        """Is ``d`` a whole ``to_dict()`` record with the right types (a cache entry is checked before it is used)?"""
        number = (int, float)
        return (
            set(d) == {*RECORD, "plan_seconds", "exposure"}
            and isinstance(d["task"], str)
            and isinstance(d["condition"], str)
            and isinstance(d["success"], bool)
            and (d["success_step"] is None or type(d["success_step"]) is int)
            and isinstance(d["terminal_error_mm"], number)
            and not isinstance(d["terminal_error_mm"], bool)
            and type(d["steps"]) is int
            and type(d["plans"]) is int
            and isinstance(d["plan_seconds"], list)
            and isinstance(d["exposure"], dict)
        )


RECORD = ("task", "condition", "success", "success_step", "terminal_error_mm", "steps", "plans")


def planning_seed(run_seed: int, task: Task | RecordedStart, call: int) -> int:
    """The CEM seed of planning call ``call`` of ``task``: shared by clean and degraded runs."""
    return stable_seed(run_seed, "plan", task.id, call)


class Agent:
    """A world model, its planner and the goal encoding for one environment."""

    def __init__(self, env: ManipEnv, model: WorldModel, planner: Planner) -> None:
        self.env, self.model, self.planner = env, model, planner

    @classmethod
    def cem(
        cls, spec: str, env_name: str, settings: CEMSettings, precision: str, checkpoint: str | None = None
    ) -> Agent:
        """The CPU agent of model ``spec`` on ``env_name`` with a CEM planner, rolling out in the resolved
        ``precision``: what the command-line evaluations run (a run's sessions build theirs from its settings)."""
        from . import envs
        from . import precision as precisions
        from .wm import load_model

        model = load_model(spec, env_name, checkpoint)
        precisions.apply(model, precision)
        return cls(envs.make(env_name), model, CEMPlanner(model, settings))

    def render(self, state: EnvState) -> tuple[np.ndarray, np.ndarray]:
        """Frame and proprioception of a stored state."""
        frame = self.env.reset_to(state)
        return frame, self.env.proprio()

    def goal(self, task: Task | RecordedStart) -> torch.Tensor:
        """The goal latent: the task's goal state rendered, or a recorded start's goal frame."""
        frame, proprio = task.goal if isinstance(task, RecordedStart) else self.render(task.goal_state)
        return self.model.encode(frame[None, None], None if proprio is None else proprio[None, None])[:, 0]

    def history(self, task: Task | RecordedStart) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        """Frames, proprioception and actions up to the start: a task's pre-roll re-rendered from its stored
        states, or a recorded start's as recorded."""
        if isinstance(task, RecordedStart):
            return task.frames, task.proprio, task.actions
        rendered = [self.render(state) for state in task.preroll_states]  # the last is the start state
        return np.stack([f for f, _ in rendered]), np.stack([p for _, p in rendered]), task.preroll_actions

    def past_actions(self, window: Window, log: list[np.ndarray]) -> torch.Tensor:
        """Normalised action blocks that followed the first T-1 entries, by the agent's own clock (clean indices)."""
        fs = self.model.frameskip
        blocks = []
        for i in window.clean_indices[:-1]:
            block = np.zeros((fs, self.model.env_action_dim), np.float32)
            got = np.asarray(log[i : i + fs], np.float32)
            block[: len(got)] = got
            blocks.append(block.reshape(-1))
        return torch.from_numpy(self.model.normalise_actions(np.stack(blocks)))[None]

    def context(self, window: Window) -> torch.Tensor:
        return self.model.encode(window.frames[None], None if window.proprio is None else window.proprio[None])

    def start(
        self, task: Task | RecordedStart, condition: Condition | None, run_seed: int
    ) -> tuple[SensingStream, list[np.ndarray]]:
        """The sensing stream filled with the pre-roll (``history``), and the action log, at the task's start."""
        stream = SensingStream(
            condition, seed=run_seed, history=self.model.history, frameskip=self.model.frameskip, task_id=task.id
        )
        frames, proprio, actions = self.history(task)
        stream.prefill(frames, proprio)
        return stream, [np.asarray(a, np.float32) for a in actions]

    def first_call(
        self, task: Task | RecordedStart, condition: Condition | None, run_seed: int, goal: torch.Tensor
    ) -> FirstCall:
        """The first planning call alone (no closed loop): what Stages 1-3 need, for fuzzing and breaking points."""
        stream, log = self.start(task, condition, run_seed)
        window = stream.planning_window()
        past = self.past_actions(window, log)
        seed = planning_seed(run_seed, task, 0)
        return FirstCall(
            window, stream.clean_window(), past, self.planner.plan(self.context(window), past, goal, seed), seed
        )

    def run(self, task: Task, taskset: TaskSet, condition: Condition | None, run_seed: int) -> Episode:
        """Run ``task`` closed loop under ``condition`` (None = clean)."""
        env, model = self.env, self.model
        goal = self.goal(task)
        stream, log = self.start(task, condition, run_seed)
        name = condition.name if condition is not None else "clean"
        ep = Episode(task.id, name, False, None, float("nan"), 0, 0)
        execute = self.planner.execute
        while ep.steps < taskset.budget and not ep.success:
            window = stream.planning_window()
            past = self.past_actions(window, log)
            seed = planning_seed(run_seed, task, ep.plans)
            start = time.perf_counter()
            plan = self.planner.plan(self.context(window), past, goal, seed)
            ep.plan_seconds.append(round(time.perf_counter() - start, 3))
            if ep.plans == 0:
                ep.first_call = FirstCall(window, stream.clean_window(), past, plan, seed)
            ep.plans += 1
            blocks = model.denormalise_actions(plan.actions[:execute])
            for action in blocks.reshape(-1, model.env_action_dim):
                frame = env.step(action)
                stream.push(frame, env.proprio())
                log.append(action.astype(np.float32))
                ep.steps += 1
                if env.success(task.goal_state, taskset.tolerance):
                    ep.success, ep.success_step = True, ep.steps
                if ep.success or ep.steps >= taskset.budget:
                    break
        ep.terminal_error_mm = env.terminal_error_mm(task.goal_state)
        ep.exposure = stream.exposure().to_dict()
        return ep


def _evaluate_one(args: tuple) -> dict:
    """Worker: load the model once per process, run one task clean."""
    from . import tasks as tasks_mod

    spec, env_name, checkpoint, settings, index, run_seed, precision = args
    key = (spec, env_name, checkpoint, settings, precision)
    if _WORKER.get("key") != key:
        torch.set_num_threads(1)
        _WORKER.update(
            key=key,
            agent=Agent.cem(spec, env_name, CEMSettings(**settings), precision, checkpoint),
            taskset=tasks_mod.load(env_name),
        )
    agent, taskset = _WORKER["agent"], _WORKER["taskset"]
    return agent.run(taskset.tasks[index], taskset, None, run_seed).to_dict()


_WORKER: dict = {}


def main(argv: list[str] | None = None) -> None:
    """``python -m pytest_wmrobust.closed_loop --wm dinowm --env scene-drawer``: clean success on a task set."""
    import argparse
    import json
    import multiprocessing as mp

    from . import precision
    from . import tasks as tasks_mod
    from .planning import PROFILES
    from .progress import Progress
    from .wm import load_model

    parser = argparse.ArgumentParser(prog="python -m pytest_wmrobust.closed_loop", description=main.__doc__)
    parser.add_argument("--wm", required=True)
    parser.add_argument("--env", required=True)
    parser.add_argument("--checkpoint", default=None)
    parser.add_argument("--profile", default="paper", choices=sorted(PROFILES))
    parser.add_argument("--tasks", type=int, default=None, help="first N tasks")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--precision", default="auto", choices=precision.PRECISIONS, help="as --wm-precision")
    parser.add_argument("--out", default=None, help="write per-task results as JSON")
    args = parser.parse_args(argv)
    resolved = precision.resolve(args.precision, load_model(args.wm, args.env, args.checkpoint), "cpu")
    taskset = tasks_mod.load(args.env)
    n = min(args.tasks or len(taskset), len(taskset))
    settings = tuple(sorted(PROFILES[args.profile].to_dict().items()))
    jobs = [(args.wm, args.env, args.checkpoint, dict(settings), i, args.seed, resolved) for i in range(n)]
    results = []
    with (
        Progress(n, "tasks", f"clean {args.wm} on {args.env} ({resolved})") as bar,
        mp.get_context("spawn").Pool(args.workers) as pool,
    ):
        for res in pool.imap(_evaluate_one, jobs):
            results.append(res)
            bar.update(1, extra=f"success {sum(r['success'] for r in results)}/{len(results)}")
    rate = sum(r["success"] for r in results) / n
    by_dir: dict[str, list[bool]] = {}
    for task, r in zip(taskset.tasks[:n], results, strict=True):
        by_dir.setdefault(task.direction, []).append(r["success"])
    print(
        f"clean success {rate:.0%} ({sum(r['success'] for r in results)}/{n});",
        ", ".join(f"{k} {sum(v)}/{len(v)}" for k, v in sorted(by_dir.items())),
        f"; median plan {np.median([s for r in results for s in r['plan_seconds']]):.1f} s",
    )
    if args.out:
        from .atomic import write_text_atomic

        command = "python -m pytest_wmrobust.closed_loop " + " ".join(
            argv if argv is not None else __import__("sys").argv[1:]
        )
        write_text_atomic(
            args.out,
            json.dumps(
                {"settings": dict(settings), "precision": resolved, "command": command, "results": results},
                indent=1,
            ),
        )


if __name__ == "__main__":
    main()
