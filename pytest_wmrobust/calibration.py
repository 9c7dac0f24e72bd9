"""The noise floor: what each stage reads when nothing is degraded, and the thresholds it suggests.

Three things a run cannot control, each paired against the run's own clean sensing on the same tasks:

* ``one_step_older``: the whole window one env step older (the pre-roll shifted by one step: the timing
  jitter of a camera that is never exactly in phase with control). Stages 1-3.
* ``rerendered``: the pre-roll rendered again, in a fresh environment. Stages 1-3; where rendering is
  bit-exact the frames are identical and every stage reads 0 (rank 1) by construction.
* ``planner_seed``: the clean closed loop again under another planner seed (run seed + 1). Stage 4; Stages
  1-3 see one context twice there and read 0 by construction.

Suggested thresholds sit ``margin`` beyond the noise: a check that passes below a value gets ``margin`` x the
noise floor's 95th percentile over tasks (the larger of the two Stage 1-3 sources), a fraction that must stay
high gets the noise's fraction / ``margin``, and the lower end of the dSR interval may fall ``margin`` x as far
as re-seeding the planner lets it. A threshold chosen so passes clean noise on all but 1 task in 20 (per-task
checks) or on the aggregate (the sensing suite's checks), with room to spare.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from . import checks, stages
from .closed_loop import Agent, FirstCall, planning_seed
from .stats import paired_outcomes

if TYPE_CHECKING:
    from collections.abc import Callable

    import torch

    from .envs.manip_env import ManipEnv
    from .recordings import RecordedStart
    from .tasks import Task

SOURCES = {
    "one_step_older": "the whole window one env step older (the pre-roll shifted by one step)",
    "rerendered": "the pre-roll rendered again in a fresh environment",
    "planner_seed": "the clean closed loop under another planner seed (run seed + 1)",
}
INTERNAL_SOURCES = ("one_step_older", "rerendered")
OTHER_SEED = 1  # planner_seed runs the clean loop under run seed + this


def one_step_older(
    agent: Agent, task: Task | RecordedStart, seed: int, goal: torch.Tensor, d_step: float
) -> stages.InternalStages:
    """Stages 1-3 of clean sensing one env step late against clean sensing on time (a delay of one step)."""
    from . import degradations

    call = agent.first_call(task, degradations.make("delay_5", steps=1), seed, goal)
    return stages.internal_stages(agent, call, goal, d_step)


def rerendered(
    agent: Agent, fresh: ManipEnv, task: Task, seed: int, goal: torch.Tensor, d_step: float
) -> tuple[stages.InternalStages, bool]:
    """Stages 1-3 of the pre-roll re-rendered by ``fresh`` against the agent's own rendering; and whether the
    two windows are bit-identical (then every stage is 0, rank 1, without planning)."""
    clean = agent.start(task, None, seed)[0].clean_window()
    stream, log = Agent(fresh, agent.model, agent.planner).start(task, None, seed)
    window = stream.planning_window()
    same = np.array_equal(window.frames, clean.frames) and (
        (window.proprio is None) == (clean.proprio is None)
        and (window.proprio is None or np.array_equal(window.proprio, np.asarray(clean.proprio)))
    )
    if same:
        return stages.InternalStages(0.0, 0.0, 0.0, 0.0, float("nan"), 1, True, 0.0), True
    past = agent.past_actions(window, log)
    plan_seed = planning_seed(seed, task, 0)
    plan = agent.planner.plan(agent.context(window), past, goal, plan_seed)
    call = FirstCall(window, clean, past, plan, plan_seed)
    return stages.internal_stages(agent, call, goal, d_step), False


def distribution(values: list[float]) -> dict:
    """Median, 95th percentile and maximum over the tasks where a value is defined (NaN: none)."""
    finite = [float(v) for v in values if v == v]
    if not finite:
        return {"n": 0, "median": math.nan, "p95": math.nan, "max": math.nan}
    return {
        "n": len(finite),
        "median": float(np.median(finite)),
        "p95": float(np.percentile(finite, 95)),
        "max": float(np.max(finite)),
    }


def internal_floor(per_task: list[stages.InternalStages], identical: int | None = None) -> dict:
    """One Stage 1-3 source over the run's tasks: the per-task distributions and the aggregate the suites check."""
    floor = {
        "d_repr": distribution([s.d_repr for s in per_task]),
        "residual": distribution([s.residual for s in per_task]),
        "clean_winner_regret": distribution([s.clean_winner_regret for s in per_task]),
        "clean_winner_rank": distribution([float(s.clean_winner_rank) for s in per_task]),
        "aggregate": stages.aggregate_internal(per_task),
        "regrets": [s.clean_winner_regret for s in per_task],  # per task, in task order (NaN: every candidate tied)
    }
    return floor | ({"identical_windows": identical} if identical is not None else {})


def over(values: list[float], limit: float) -> float:
    """The fraction of tasks whose value exceeds ``limit`` (an undefined value counts as exceeding it)."""
    return float(np.mean([not v <= limit for v in values])) if values else math.nan


def outcome_floor(first: list[bool], second: list[bool]) -> dict:
    """Stage 4 of clean against clean under another planner seed: paired outcomes with the dSR interval."""
    return paired_outcomes(first, second).to_dict()


def _up(x: float) -> float:
    """Rounded up to two significant digits (a suggested upper threshold never sits below what it was derived from)."""
    if not x > 0 or math.isinf(x):
        return 0.0 if x == 0 else x
    scale = 10 ** (math.floor(math.log10(x)) - 1)
    return math.ceil(x / scale - 1e-9) * scale


def _down(x: float) -> float:
    """Rounded down to two decimals (a suggested lower threshold never sits above what it was derived from)."""
    return math.floor(x * 100 + 1e-9) / 100


def suggest(floors: dict[str, dict], margin: float) -> dict[str, dict]:
    """Per threshold key: the suggested ``value`` and its ``derivation`` (a sentence), from the measured floors."""
    out: dict[str, dict] = {}
    internal = [floors[s] | {"source": s} for s in INTERNAL_SOURCES if s in floors]
    for key, metric in (("repr_max", "d_repr"), ("residual_max", "residual"), ("regret_max", "clean_winner_regret")):
        measured = [(f[metric]["p95"], f["source"]) for f in internal if f[metric]["n"]]
        if not measured:
            continue
        p95, source = max(measured)
        out[key] = {
            "value": _up(margin * p95),
            "derivation": f"{margin:g} x the 95th percentile of {metric} over tasks under {source} ({p95:.3g})",
        }
    same = [(f["aggregate"]["same_top_fraction"], f["source"]) for f in internal]
    if same:
        fraction, source = min(same)
        out["same_top_min"] = {
            "value": _down(fraction / margin),
            "derivation": f"the same-top fraction under {source} ({fraction:.3g}) / {margin:g}",
        }
    if "planner_seed" in floors:
        low = floors["planner_seed"]["ci_low"]
        out["dsr_lower_min"] = {
            "value": max(-1.0, _down(margin * low)),
            "derivation": f"{margin:g} x the dSR interval's lower end of clean vs clean under another planner seed "
            f"({low:+.3g}, {floors['planner_seed']['n']} tasks)",
        }
    return out


def toml_block(model: str, suggested: dict[str, dict], source: str) -> str:
    """The suggested thresholds as a ``[tool.wmrobust.models.<model>]`` block, each with how it was derived."""
    key = model if model.replace("_", "").replace("-", "").isalnum() else f'"{model}"'
    lines = [
        f"# Suggested by pytest --wm={model} --suite=calibrate ({source}).",
        f"[tool.wmrobust.models.{key}]",
    ]
    for name, s in suggested.items():
        lines += [f"# {s['derivation']}", f"{name} = {s['value']:.6g}"]
    return "\n".join(lines) + "\n"


# stage test -> (threshold key, the noise metric it is judged on)
STAGES = {
    "representation": ("repr_max", "d_repr"),
    "prediction": ("residual_max", "residual"),
    "planning": ("same_top_min", "same_top_fraction"),
    "planning_per_task": ("regret_max", "clean_winner_regret"),
    "outcome": ("dsr_lower_min", "ci_low"),
}


def sources_for(stage: str, recorded: bool = False) -> tuple[str, ...]:
    """The noise sources a stage is judged on: the planner seed for Stage 4, the other two for Stages 1-3; on
    recorded episodes only the window one step older (nothing to re-render, no closed loop)."""
    if stage == "outcome":
        return () if recorded else ("planner_seed",)
    return ("one_step_older",) if recorded else INTERNAL_SOURCES


PER_TASK_FAILURES = 0.05  # a per-task check may fail clean noise on at most this fraction of tasks


def judge(stage: str, floors: dict[str, dict], threshold: Callable[[str], float]) -> tuple[checks.StageCheck, str]:
    """The run's threshold for ``stage`` judged on the noise floor, as the suites would judge a condition; and
    the noise source it was judged on (the one that comes nearest to failing it)."""
    if stage not in STAGES:
        raise ValueError(f"unknown calibration stage {stage!r}; allowed: {', '.join(STAGES)}")
    key = STAGES[stage][0]
    if stage == "outcome":
        o = floors["planner_seed"]
        return checks.outcome(o["ci_low"], threshold(key), o["n"]), "planner_seed"
    found = []
    for source in [s for s in INTERNAL_SOURCES if s in floors]:
        agg = floors[source]["aggregate"]
        if stage == "representation":
            check = checks.representation(agg["d_repr"], threshold(key))
        elif stage == "prediction":
            check = checks.prediction(agg["residual"], threshold(key))
        elif stage == "planning":
            check = checks.planning(agg["same_top_fraction"], threshold(key))
        else:
            check = checks.StageCheck(
                "planner_preference",
                f"fraction of tasks with clean_winner_regret > {threshold(key):g}",
                over(floors[source]["regrets"], threshold(key)),
                PER_TASK_FAILURES,
                "at_most",
            )
        found.append((check.passed, _closeness(check), check, source))
    _, _, check, source = min(found, key=lambda f: (f[0], -f[1]))
    return check, source


def stage_floor(stage: str, floors: dict[str, dict]) -> dict[str, dict]:
    """What the report shows of the noise floor for ``stage``: per source, its metric's distribution over tasks
    (or the aggregate the suite checks), and for re-rendering how many windows were bit-identical."""
    if stage == "outcome":
        return {"planner_seed": floors["planner_seed"]}
    metric = STAGES[stage][1]
    out = {}
    for source in [s for s in INTERNAL_SOURCES if s in floors]:
        f = floors[source]
        shown = {} if stage == "planning" else dict(f[metric])  # same-top has no per-task distribution
        shown |= {"aggregate": f["aggregate"][AGGREGATE[metric]], "tasks": f["aggregate"]["n"]}
        out[source] = shown | ({"identical_windows": f["identical_windows"]} if "identical_windows" in f else {})
    return out


# noise metric -> the aggregate the suites check it by
AGGREGATE = {
    "d_repr": "d_repr",
    "residual": "residual",
    "same_top_fraction": "same_top_fraction",
    "clean_winner_regret": "median_regret",
}


def _closeness(check: checks.StageCheck) -> float:
    """How near a check's value is to failing it (larger: nearer), for choosing the source to report."""
    value = float(check.value)
    if value != value:
        return math.inf
    return value - check.threshold if check.direction in ("below", "at_most") else check.threshold - value
