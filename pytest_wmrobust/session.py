"""The run's state: the environment, model, planner and task set, and every condition's stage results.

One ``WmSession`` per pytest process (controller or xdist worker). A condition's
results are gathered the first time one of its stage tests asks, from one entry
per task in :class:`~.cache.RunCache` (as are clean runs and d_step): workers
that ask for the same condition split its tasks, and every worker and later run
reuses what is stored, so the numbers never depend on who computed them.
Data flows one way: env -> sensing -> model -> planner -> stages -> report.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property, partial
from pathlib import Path
from typing import TYPE_CHECKING

from . import stages
from .settings import RunSettings

if TYPE_CHECKING:
    import torch

    from .cache import RunCache
    from .closed_loop import Agent
    from .degradations import Condition
    from .envs.manip_env import ManipEnv
    from .probe import Probe
    from .recordings import RecordedStart, Recording
    from .tasks import Task, TaskSet
    from .wm import WorldModel


def worker_device(spec: str, worker: str | None, devices: int) -> str:
    """The torch device of this process: ``cuda:*`` spreads xdist workers over ``devices`` GPUs (gw0 -> cuda:0, ...)."""
    if not spec.endswith(":*"):
        return spec
    if devices < 1:
        raise ValueError(f"--wm-device {spec}: no {spec[:-2]} devices are visible to this process")
    index = int(worker[2:]) if worker and worker.startswith("gw") and worker[2:].isdigit() else 0
    return f"{spec[:-2]}:{index % devices}"


@dataclass
class ConditionResult:
    """Stages 1-4 of one condition over the run's tasks: per task and aggregated."""

    condition: dict
    model: str = ""
    clean_solved_only: bool = False  # evaluated on the tasks the model solves under clean sensing (the cube suite)
    per_task: list[dict] = field(default_factory=list)
    internal: dict = field(default_factory=dict)
    outcome: dict | None = field(default_factory=dict)  # None: not measured (recorded episodes have no closed loop)
    exposure: dict = field(default_factory=dict)
    frames: dict = field(default_factory=dict)  # the worst task's first-call window as PNG (HTML only, not report.json)

    def to_dict(self) -> dict:
        return {
            "condition": self.condition,
            "model": self.model,
            "clean_solved_only": self.clean_solved_only,
            "tasks": len(self.per_task),
            "per_task": self.per_task,
            "stages": {"internal": self.internal, "outcome": self.outcome},
            "exposure": self.exposure,
        }


class WmSession:
    """Lazily built run objects and memoised condition results."""

    def __init__(
        self,
        settings: RunSettings,
        cache_dir: Path,
        model: str | None = None,
        progress: Callable[[dict], None] | None = None,
    ) -> None:
        self.settings = settings
        self.progress = progress  # told of each finished episode (``live``)
        self.model = model or settings.wm  # the --wm spec this session loads
        self.cache_dir = cache_dir
        self.results: dict[tuple[str, bool], ConditionResult] = {}
        self._goals: dict[str, torch.Tensor] = {}
        self.frontiers: dict[str, dict] = {}
        self.recoveries: dict[str, dict] = {}
        self.noise: dict[str, dict] = {}  # noise source -> its floor on the run's tasks (``noise_floor``)

    @cached_property
    def env(self) -> ManipEnv:
        from . import envs

        return envs.make(self.settings.env, envs.RENDERS[self.settings.render])

    @cached_property
    def taskset(self) -> TaskSet:
        from . import tasks

        return tasks.load(self.settings.env)

    @cached_property
    def recordings(self) -> list[Recording]:
        """``--wm-episodes``: the recorded episodes (empty without it)."""
        from . import recordings

        return [] if self.settings.episodes is None else recordings.load_folder(self.settings.episodes)

    @cached_property
    def tasks(self) -> list[Task | RecordedStart]:
        """The run's tasks, or with ``--wm-episodes`` its recorded start points: all, the first N, or the numbered
        ones (``--wm-tasks``; in range: checked at start)."""
        from . import recordings, tasks

        if self.settings.episodes is None:
            return tasks.pick(self.taskset.tasks, self.settings.tasks)
        model, s = self.agent.model, self.settings
        points = recordings.starts(self.recordings, model.history, model.frameskip, s.episode_stride, s.goal_offset)
        return tasks.pick(points, s.tasks)

    @property
    def sim_tasks(self) -> list[Task]:
        """The run's simulator tasks, for what needs a closed loop or a renderer (an error on recorded episodes)."""
        if self.recorded:
            raise ValueError(
                "this needs the simulator's tasks (a closed loop or re-rendering); recorded episodes "
                "(--wm-episodes) give Stages 1-3 of first planning calls only"
            )
        return self.tasks  # type: ignore[return-value]  # simulator tasks whenever nothing is recorded

    @property
    def recorded(self) -> bool:
        """Does the run measure recorded episodes (Stages 1-3 only) rather than the simulator's tasks?"""
        return self.settings.episodes is not None

    @cached_property
    def task_version(self) -> str:
        """What identifies the run's tasks: the task set's version, or the recorded set's (``recordings.version``)."""
        from . import recordings

        return recordings.version(self.recordings) if self.recorded else self.taskset.version

    @cached_property
    def _loaded(self) -> tuple[WorldModel, str]:
        """The model on this process's device, rolling out in ``--wm-precision`` resolved for it, and that name."""
        import torch

        from . import precision
        from .wm import load_model

        torch.set_num_threads(self.settings.threads)
        spec = self.settings.device
        count = torch.cuda.device_count() if spec.startswith("cuda") else 1
        device = worker_device(spec, os.environ.get("PYTEST_XDIST_WORKER"), count)
        model = load_model(self.model, self.settings.env, self.settings.checkpoint, device)
        resolved = precision.resolve(self.settings.precision, model, spec)
        precision.apply(model, resolved)
        return model, resolved

    @property
    def precision(self) -> str:
        """``--wm-precision`` resolved for this session's model and device: "fp32" or "bf16"."""
        return self._loaded[1]

    @cached_property
    def agent(self) -> Agent:
        from .closed_loop import Agent
        from .planning import PROFILES, make_planner

        model = self._loaded[0]
        return Agent(self.env, model, make_planner(self.settings.planner, model, PROFILES[self.settings.profile]))

    @cached_property
    def clean_cache(self) -> RunCache:
        from .cache import RunCache

        return RunCache(self.cache_dir, "clean")

    @cached_property
    def degraded_cache(self) -> RunCache:
        from .cache import RunCache

        return RunCache(self.cache_dir, "degraded")

    @cached_property
    def d_step(self) -> float:
        """The model's clean one-step change over the whole task set, or every recorded episode (never the run's
        subset), computed once, cached."""
        from .cache import RunCache

        agent = self.agent
        count = len(self.recordings) if self.recorded else len(self.taskset)

        def measure() -> dict:
            sequences = (
                [(r.frames, r.proprio) for r in self.recordings]
                if self.recorded
                else [agent.history(t)[:2] for t in self.taskset.tasks]  # the pre-rolls, rendered
            )
            return {"d_step": stages.step_scale(agent.model, sequences, agent.model.frameskip), "tasks": count}

        fields = {k: self.run_fields()[k] for k in ("model_digest", "env", "taskset_version", "numerics")}
        entry = RunCache(self.cache_dir, "d_step").get(
            fields,
            measure,
            valid=lambda v: isinstance(v["d_step"], float) and v["d_step"] > 0 and v["tasks"] == count,
        )
        return entry["d_step"]

    @cached_property
    def numerics(self) -> dict:
        """The numeric stack of this process (``stack.numerics``): part of every cache key and of the report."""
        from . import stack

        return stack.numerics(self.settings.device, self.precision, self.settings.render)

    def run_fields(self) -> dict:
        """What identifies this run's numbers (also the clean-cache key, with the task id)."""
        model = self.agent.model
        return {
            "model": self.model,
            "model_digest": model.digest,
            "env": self.settings.env,
            "taskset_version": self.task_version,
            "seed": self.settings.seed,
            "planner": self.agent.planner.describe(),
            "numerics": self.numerics,
            "distance": getattr(model, "distance_doc", "the model's own distance() (its planner cost)"),
        }

    def report_fields(self) -> dict:
        """What the report says of this run: its identity (``run_fields``), d_step, and where recorded starts
        came from (not part of cache keys: the episodes' digests are, in ``taskset_version``)."""
        return (
            self.run_fields() | {"d_step": self.d_step} | ({"recorded": self.recorded_fields} if self.recorded else {})
        )

    @cached_property
    def recorded_fields(self) -> dict:
        """What a recorded run measured: the folder, each episode file (digest, frames) and how starts were chosen."""
        s = self.settings
        assert s.episodes is not None
        folder = s.episodes.relative_to(Path.cwd()) if s.episodes.is_relative_to(Path.cwd()) else s.episodes
        return {
            "folder": str(folder),  # as a reader of the report can follow it from where the run started
            "episodes": [{"file": r.path.name, "sha256": r.digest, "frames": len(r.frames)} for r in self.recordings],
            "stride": s.episode_stride,
            "goal_offset": s.goal_offset,
            "start_points": len(self.tasks),
        }

    @cached_property
    def probe(self) -> Probe:
        """First-call Stages 1-3 for any parameters, memoised (fuzzing and breaking points)."""
        from .probe import Probe

        return Probe(self)

    def frontier(self, name: str, threshold: Callable[[str], float]) -> dict:
        """Breaking points of condition ``name`` per internal stage, on the run's tasks (searched on first request)."""
        if name not in self.frontiers:
            from . import checks, frontier
            from .severity import SEVERITIES

            probe = self.probe
            probe.allow(None)
            self.frontiers[name] = frontier.search(
                SEVERITIES[name],
                lambda params: checks.internal(probe.aggregate(name, params), threshold, per_task=True),
                self.settings.frontier_steps,
            )
        return self.frontiers[name]

    def recovery(self, name: str) -> dict:
        """The recovery counterfactual of condition ``name`` on every task: per pair and summarised."""
        if name not in self.recoveries:
            from . import degradations, recovery

            cond = degradations.make(name)
            pairs = [recovery.counterfactual(self.agent, t, cond, self.settings.seed, self.goal(t)) for t in self.tasks]
            self.recoveries[name] = {"condition": name, "pairs": pairs, "summary": recovery.summarise(pairs)}
        return self.recoveries[name]

    def goal(self, task: Task | RecordedStart) -> torch.Tensor:
        """The goal latent of ``task`` (always clean), encoded once per process."""
        if task.id not in self._goals:
            self._goals[task.id] = self.agent.goal(task)
        return self._goals[task.id]

    def _clean_job(
        self, task: Task, seed: int | None = None
    ) -> tuple[dict, Callable[[], dict], Callable[[dict], bool]]:
        """The clean episode of ``task`` under the run's seed (or ``seed``), as a run-cache job."""
        from .closed_loop import Episode

        seed = self.settings.seed if seed is None else seed
        return (
            self.run_fields() | {"task": task.id, "seed": seed},
            lambda: self.agent.run(task, self.taskset, None, seed).to_dict(),
            Episode.is_record,
        )

    def noise_floor(self, sources: tuple[str, ...]) -> dict[str, dict]:
        """What the stages read on the run's tasks when nothing is degraded, per noise source (``calibration``):
        each source measured on first request (cached on disk per task), so a run asks only for what it checks."""

        for name in sources:
            if name not in self.noise:
                self.noise[name] = self._outcome_noise() if name == "planner_seed" else self._internal_noise(name)
        return {name: self.noise[name] for name in sources}

    def _internal_noise(self, name: str) -> dict:
        from . import calibration, envs
        from .cache import RunCache
        from .tasks import Task

        seed, agent = self.settings.seed, self.agent
        fresh = envs.make(self.settings.env, envs.RENDERS[self.settings.render]) if name == "rerendered" else None

        def measure(t: Task | RecordedStart) -> dict:
            if fresh is None:
                return {"internal": calibration.one_step_older(agent, t, seed, self.goal(t), self.d_step).to_dict()}
            assert isinstance(t, Task)  # re-rendering needs a simulator task (``sim_tasks``)
            found, same = calibration.rerendered(agent, fresh, t, seed, self.goal(t), self.d_step)
            return {"internal": found.to_dict(), "identical": same}

        tasks = self.tasks if fresh is None else self.sim_tasks
        jobs = [
            (self.run_fields() | {"task": t.id, "noise": name}, partial(measure, t), _is_noise_record) for t in tasks
        ]
        entries = RunCache(self.cache_dir, "noise").get_all(jobs, self._announce("degraded", tasks, name))
        per_task = [stages.InternalStages(**e["internal"]) for e in entries]
        identical = sum(e["identical"] for e in entries) if fresh is not None else None
        return calibration.internal_floor(per_task, identical)

    def _outcome_noise(self) -> dict:
        from . import calibration

        tasks, other = self.sim_tasks, self.settings.seed + calibration.OTHER_SEED
        first = self.clean_cache.get_all([self._clean_job(t) for t in tasks], self._announce("clean", tasks))
        second = self.clean_cache.get_all(
            [self._clean_job(t, other) for t in tasks], self._announce("degraded", tasks, "planner_seed")
        )
        return calibration.outcome_floor([e["success"] for e in first], [e["success"] for e in second])

    @cached_property
    def solved_tasks(self) -> list[Task]:
        """The run's tasks this model solves under clean sensing (clean runs cached as for every condition)."""
        tasks = self.sim_tasks
        clean = self.clean_cache.get_all([self._clean_job(t) for t in tasks], self._announce("clean", tasks))
        return [t for t, ep in zip(tasks, clean, strict=True) if ep["success"]]

    def _announce(
        self, kind: str, tasks: Sequence[Task | RecordedStart], condition: str | None = None
    ) -> Callable[[int, bool], None] | None:
        """The ``done`` callback of a cache pass that tells ``progress`` of each finished episode."""
        if self.progress is None:
            return None
        progress = self.progress
        return lambda i, computed: progress(
            {
                "model": self.model,
                "kind": kind,
                "condition": condition,
                "task": tasks[i].id,
                "of": len(tasks),
                "computed": computed,
            }
        )

    def condition(self, name: str, clean_solved_only: bool = False) -> ConditionResult:
        """Stages 1-4 of condition ``name`` on every task, or on the clean-solved ones (gathered on first request)."""
        if (name, clean_solved_only) in self.results:
            return self.results[name, clean_solved_only]
        from . import degradations
        from .closed_loop import Episode

        cond = degradations.make(name)
        result = ConditionResult(cond.to_dict(), self.model, clean_solved_only)
        if self.recorded:
            return self._recorded_condition(cond, result)
        tasks = self.solved_tasks if clean_solved_only else self.sim_tasks
        if not tasks:
            raise ValueError(
                f"{self.model} solves none of the {len(self.tasks)} {self.settings.env} tasks under clean "
                "sensing, so no task is left to degrade"
            )
        cleans = self.clean_cache.get_all([self._clean_job(t) for t in tasks], self._announce("clean", tasks))
        jobs = [
            (
                self.run_fields() | {"task": t.id, "condition": cond.to_dict()},
                partial(self._degraded_task, t, cond),
                _is_degraded_record,
            )
            for t in tasks
        ]
        internal, clean_eps, deg_eps = [], [], []
        entries = self.degraded_cache.get_all(jobs, self._announce("degraded", tasks, name))
        for task, clean_record, entry in zip(tasks, cleans, entries, strict=True):
            clean, degraded = Episode(**clean_record), Episode(**entry["degraded"])
            internal.append(stages.InternalStages(**entry["internal"]))
            clean_eps.append(clean)
            deg_eps.append(degraded)
            result.per_task.append(
                {
                    "task": task.id,
                    "direction": task.direction,
                    **entry["internal"],
                    "first_window_clean": entry["first_window_clean"],
                    "clean": clean.to_dict(),
                    "degraded": entry["degraded"],
                }
            )
        result.internal = stages.aggregate_internal(internal)
        result.outcome = stages.outcome(clean_eps, deg_eps)
        result.exposure = stages.exposure(clean_eps, deg_eps)
        result.frames = self._worst_task_frames(tasks, result, cond)
        self.results[name, clean_solved_only] = result
        return result

    def _recorded_condition(self, cond: Condition, result: ConditionResult) -> ConditionResult:
        """Stages 1-3 of ``cond`` on every recorded start point (no closed loop: Stage 4 stays unmeasured)."""
        from .recordings import RecordedStart

        tasks = [t for t in self.tasks if isinstance(t, RecordedStart)]
        jobs = [
            (
                self.run_fields() | {"task": t.id, "condition": cond.to_dict()},
                partial(self._recorded_task, t, cond),
                _is_recorded_record,
            )
            for t in tasks
        ]
        entries = self.degraded_cache.get_all(jobs, self._announce("degraded", tasks, cond.name))
        for task, entry in zip(tasks, entries, strict=True):
            result.per_task.append({"task": task.id, "direction": "recorded", **entry["internal"]} | entry["window"])
        result.internal = stages.aggregate_internal([stages.InternalStages(**e["internal"]) for e in entries])
        result.outcome = None
        result.exposure = stages.first_window_exposure(cond, [e["window"] for e in entries])
        result.frames = self._worst_task_frames(tasks, result, cond)
        self.results[cond.name, False] = result
        return result

    def _recorded_task(self, task: RecordedStart, cond: Condition) -> dict:
        """One recorded start point under one condition: Stages 1-3 of its first planning call, and what that
        call's window carried."""
        goal = self.goal(task)
        call = self.agent.first_call(task, cond, self.settings.seed, goal)
        corrupted = call.window.corrupted
        return {
            "internal": stages.internal_stages(self.agent, call, goal, self.d_step).to_dict(),
            "window": {
                "first_window_clean": call.window_clean,
                "first_window_corrupted": bool(any(corrupted)),
                "first_window_latest_corrupted": bool(corrupted[-1]),
            },
        }

    def _worst_task_frames(
        self, tasks: Sequence[Task | RecordedStart], result: ConditionResult, cond: Condition
    ) -> dict:
        """The first-call window of the condition's worst task, clean beside degraded, as a PNG for the HTML report.

        Worst: the down-flip whose terminal error grew most, else the largest Stage 1 shift.
        """
        from .gallery import window_pair

        rows = result.per_task
        flips = [r for r in rows if "clean" in r and r["clean"]["success"] and not r["degraded"]["success"]]
        if flips:
            row = max(flips, key=lambda r: r["degraded"]["terminal_error_mm"] - r["clean"]["terminal_error_mm"])
            grew = row["degraded"]["terminal_error_mm"] - row["clean"]["terminal_error_mm"]
            why = f"down-flip, terminal error {grew:+.0f} mm (the most)"
        else:
            row = max(rows, key=lambda r: r["d_repr"] if r["d_repr"] == r["d_repr"] else -1.0)
            why = f"no down-flip; largest Stage 1 shift ({row['d_repr']:.3g})"
        task = next(t for t in tasks if t.id == row["task"])
        stream, _ = self.agent.start(task, cond, self.settings.seed)
        seen = stream.planning_window()  # the first planning call's window, as the run consumed it
        picture = window_pair(stream.clean_window(), seen, f"{cond.name} on {task.id}", why)
        return {"task": task.id, "why": why, "png": picture}

    def _degraded_task(self, task: Task, cond: Condition) -> dict:
        """One task under one condition: the closed-loop episode and Stages 1-3 of its first planning call."""
        degraded = self.agent.run(task, self.taskset, cond, self.settings.seed)
        call = degraded.first_call
        if call is None:
            raise ValueError(f"{task.id}: its budget of {self.taskset.budget} env steps left no planning call")
        internal = stages.internal_stages(self.agent, call, self.goal(task), self.d_step)
        return {
            "internal": internal.to_dict(),
            "degraded": degraded.to_dict(),
            "first_window_clean": call.window_clean,
        }


def _is_internal_record(internal: dict) -> bool:
    """Is a cached Stages 1-3 record whole and of the right types?"""
    from dataclasses import fields

    types = {f.name: f.type for f in fields(stages.InternalStages)}
    return set(internal) == set(types) and all(
        isinstance(internal[k], bool)
        if t == "bool"
        else (type(internal[k]) is int if t == "int" else isinstance(internal[k], float))
        for k, t in types.items()
    )


def _is_degraded_record(value: dict) -> bool:
    """Is a cached degraded entry whole and of the right types (checked before it is used)?"""
    from .closed_loop import Episode

    return (
        set(value) == {"internal", "degraded", "first_window_clean"}
        and isinstance(value["first_window_clean"], bool)
        and Episode.is_record(value["degraded"])
        and _is_internal_record(value["internal"])
    )


def _is_recorded_record(value: dict) -> bool:
    """Is a cached recorded-start entry (Stages 1-3 and its first window's flags) whole?"""
    window = value.get("window")
    return (
        set(value) == {"internal", "window"}
        and _is_internal_record(value["internal"])
        and isinstance(window, dict)
        and set(window) == {"first_window_clean", "first_window_corrupted", "first_window_latest_corrupted"}
        and all(isinstance(v, bool) for v in window.values())
    )


def _is_noise_record(value: dict) -> bool:
    """Is a cached noise-floor entry (Stages 1-3, and for re-rendering whether the windows were identical) whole?"""
    return (
        set(value) <= {"internal", "identical"}
        and _is_internal_record(value.get("internal", {}))
        and isinstance(value.get("identical", False), bool)
    )
