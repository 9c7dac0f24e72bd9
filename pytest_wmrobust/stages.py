"""The four stages of method section 5, per task and aggregated.

Stages 1-3 are measured at the task's start state on the first history window
(built from the pre-roll), using the planner's own latent distance ``d``:

1. representation: D_repr = d(E(clean window), E(degraded window)) / d_step,
   and D_0,current for the latest entry alone;
2. prediction: the degraded planner's selected sequence a* rolled out from both
   contexts; D_5 / D_context;
3. planning: the 300 iteration-0 candidates scored under both contexts; the
   clean winner's rank under degraded scores (1 = best, ties by index), and
   its regret: how much worse the degraded scores find it than their best,
   as a fraction of the way from their best to their median candidate (0: it
   stays the best; 1: it looks like a typical candidate). Rank counts
   near-tied candidates as lost places; regret weighs them by cost, so it
   means something on one task;
4. outcome: paired closed-loop success (see :mod:`pytest_wmrobust.stats`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch

from .closed_loop import Agent, Episode, FirstCall
from .stats import paired_outcomes

if TYPE_CHECKING:
    from .degradations import Condition
    from .wm import WorldModel

LARGE_ERROR_MM = 40.0  # a terminal-error increase wider than one success tolerance
ENCODE_CHUNK = 256  # frames ``step_scale`` encodes at once


def window_distance(model: WorldModel, a: torch.Tensor, b: torch.Tensor) -> float:
    """d between two encoded windows (1, T, L): the per-frame distance averaged over the window."""
    return float(model.distance(a, b).mean())


def step_scale(model: WorldModel, histories: list[tuple[np.ndarray, np.ndarray | None]], frameskip: int) -> float:
    """d_step: the median over clean frame sequences (the task set's pre-rolls, or recorded episodes) of their mean
    one-step change d(E(f_t), E(f_t+frameskip)); ``histories`` holds each sequence's frames and proprioception."""
    per_sequence = []
    for frames, proprio in histories:
        chunks = [  # long recordings are encoded in pieces (a pre-roll is one), so memory stays bounded
            model.encode(
                frames[None, i : i + ENCODE_CHUNK], None if proprio is None else proprio[None, i : i + ENCODE_CHUNK]
            )[0]
            for i in range(0, len(frames), ENCODE_CHUNK)
        ]
        z = torch.cat(chunks)
        per_sequence.append(float(model.distance(z[:-frameskip], z[frameskip:]).mean()))
    return float(np.median(per_sequence))


@dataclass(frozen=True)
class InternalStages:
    """Stages 1-3 of one task under one condition."""

    d_repr: float
    d0_current: float
    d_context: float
    d5: float
    residual: float  # D_5 / D_context (nan when the contexts are identical)
    clean_winner_rank: int
    same_top: bool
    clean_winner_regret: float  # (deg[w] - min deg) / (median deg - min deg); nan when every candidate ties

    def to_dict(self) -> dict:
        return asdict(self)


def internal_stages(agent: Agent, call: FirstCall, goal: torch.Tensor, d_step: float) -> InternalStages:
    """Stages 1-3 from the degraded run's first planning call."""
    model, planner = agent.model, agent.planner
    clean_ctx, deg_ctx = agent.context(call.clean_window), agent.context(call.window)
    d_context = window_distance(model, clean_ctx, deg_ctx)
    d_current = float(model.distance(clean_ctx[:, -1], deg_ctx[:, -1]).mean())
    a_star = torch.as_tensor(call.plan.actions)[None].to(clean_ctx.device)
    past = call.past_actions.to(clean_ctx.device)
    d5 = float(
        model.distance(
            model.rollout(clean_ctx, past, a_star)[:, -1], model.rollout(deg_ctx, past, a_star)[:, -1]
        ).mean()
    )
    cand = call.plan.candidates
    clean_scores = planner.score(clean_ctx, call.past_actions, goal, cand)
    deg_scores = planner.score(deg_ctx, call.past_actions, goal, cand)
    winner = int(torch.argmin(clean_scores))
    w = deg_scores[winner]
    ahead = (deg_scores < w) | ((deg_scores == w) & (torch.arange(len(cand)) < winner))
    rank = int(ahead.sum()) + 1
    return InternalStages(
        d_context / d_step,
        d_current / d_step,
        d_context,
        d5,
        d5 / d_context if d_context > 0 else float("nan"),
        rank,
        rank == 1,
        regret(deg_scores, winner),
    )


def regret(scores: torch.Tensor, chosen: int) -> float:
    """How much worse ``scores`` (costs) find candidate ``chosen`` than their best, in units of the median's gap."""
    best, typical = float(scores.min()), float(scores.median())
    return (float(scores[chosen]) - best) / (typical - best) if typical > best else float("nan")


def aggregate_internal(per_task: list[InternalStages]) -> dict:
    """Condition-level Stages 1-3: means of the distances, the mean (and median) of per-task D5/Dcontext ratios,
    rank and regret statistics, same-top count."""
    ranks = np.array([s.clean_winner_rank for s in per_task])

    def mean(key: str) -> float:  # over the tasks where it is defined (a residual is nan when nothing shifted)
        values = [v for v in (getattr(s, key) for s in per_task) if v == v]
        return float(np.mean(values)) if values else float("nan")

    residuals = [s.residual for s in per_task if s.residual == s.residual]
    regrets = [s.clean_winner_regret for s in per_task if s.clean_winner_regret == s.clean_winner_regret]
    residual = mean("residual")  # the mean of per-task ratios D5/Dcontext over the tasks whose context shifted
    if not residuals and per_task and all(s.d_context == 0 and s.d5 == 0 for s in per_task):
        residual = 0.0  # no context shifted anywhere: nothing entered, so nothing persisted (not "unmeasured")
    return {
        "d_repr": mean("d_repr"),
        "d0_current": mean("d0_current"),
        "d_context": mean("d_context"),
        "d5": mean("d5"),
        "residual": residual,
        "residual_median": float(np.median(residuals)) if residuals else float("nan"),
        "median_rank": float(np.median(ranks)),
        "worst_rank": int(ranks.max()),
        "median_regret": float(np.median(regrets)) if regrets else float("nan"),
        "worst_regret": float(np.max(regrets)) if regrets else float("nan"),
        "same_top": int(sum(s.same_top for s in per_task)),
        "same_top_fraction": float(np.mean([s.same_top for s in per_task])),
        "n": len(per_task),
    }


def outcome(clean: list[Episode], degraded: list[Episode]) -> dict:
    """Stage 4 over paired episodes: success rates, dSR with Tango's interval, flips, terminal errors."""
    paired = paired_outcomes([e.success for e in clean], [e.success for e in degraded])
    increase = np.array([d.terminal_error_mm - c.terminal_error_mm for c, d in zip(clean, degraded, strict=True)])
    clean_ok = np.array([c.success for c in clean])
    return paired.to_dict() | {
        "terminal_error_mm_clean": float(np.median([e.terminal_error_mm for e in clean])),
        "terminal_error_mm_degraded": float(np.median([e.terminal_error_mm for e in degraded])),
        "large_error_increases": int((increase >= LARGE_ERROR_MM).sum()),
        "large_error_increases_among_clean_successes": int(((increase >= LARGE_ERROR_MM) & clean_ok).sum()),
    }


def exposure(clean: list[Episode], degraded: list[Episode]) -> dict:
    """Temporal exposure over tasks, and Stage 4 on the planner-exposed subset (the paper's "14/17 (9/12)")."""
    exp = [e.exposure for e in degraded]
    subset = [i for i, e in enumerate(exp) if e.get("exposed")]
    return {
        "kind": exp[0].get("kind", "") if exp else "",
        "n": len(exp),
        "tasks_exposed": len(subset),
        "tasks_latest_exposed": sum(bool(e.get("latest_exposed")) for e in exp),
        "tasks_first_call_exposed": sum(bool(e.get("first_call_exposed")) for e in exp),
        "calls": sum(e.get("calls", 0) for e in exp),
        "calls_exposed": sum(e.get("calls_exposed", 0) for e in exp),
        "calls_latest": sum(e.get("calls_latest", 0) for e in exp),
        "exposed_subset": {
            "n": len(subset),
            "clean_successes": sum(clean[i].success for i in subset),
            "degraded_successes": sum(degraded[i].success for i in subset),
        },
    }


def first_window_exposure(condition: Condition, windows: list[dict]) -> dict:
    """Temporal exposure where only first planning calls exist (recorded episodes): how many start points'
    first window carried a corrupted entry, and how many a corrupted latest entry."""
    kind = condition.parts[1].episode(0).kind if condition.parts[1] is not None else ""
    return {
        "kind": kind,
        "n": len(windows),
        "first_call_only": True,
        "tasks_first_call_exposed": sum(w["first_window_corrupted"] for w in windows),
        "tasks_first_call_latest_exposed": sum(w["first_window_latest_corrupted"] for w in windows),
    }


def transitions(conditions: dict[str, dict]) -> dict:
    """Per family, over tasks x conditions: outcome flips, large terminal-error increases and how they overlap.

    ``conditions`` maps a condition to its result dict (its ``condition`` record, which names its family, and
    ``per_task`` rows with ``clean`` and ``degraded`` episodes); for transient occlusion, down-flips are split by
    whether the first planning window was clean.
    """
    out: dict[str, dict] = {}
    for name, res in conditions.items():
        if (
            "stages" in res and res["stages"].get("outcome") is None
        ):  # recorded episodes: no closed loop, no outcome to move
            continue
        fam = out.setdefault(
            res["condition"]["family"],
            {
                "conditions": [],
                "pairs": 0,
                "clean_successes": 0,
                "down_flips": 0,
                "up_flips": 0,
                "large_error_increases_among_clean_successes": 0,
                "down_flips_with_large_error": 0,
            },
        )
        fam["conditions"].append(name)
        for row in res["per_task"]:
            c, d = row["clean"], row["degraded"]
            large = c["success"] and d["terminal_error_mm"] - c["terminal_error_mm"] >= LARGE_ERROR_MM
            down = c["success"] and not d["success"]
            fam["pairs"] += 1
            fam["clean_successes"] += c["success"]
            fam["down_flips"] += down
            fam["up_flips"] += d["success"] and not c["success"]
            fam["large_error_increases_among_clean_successes"] += large
            fam["down_flips_with_large_error"] += down and large
            if name == "transient_occlusion":
                occ = fam.setdefault(
                    "transient_occlusion",
                    {"down_flips_first_plan_clean": 0, "down_flips_first_plan_occluded": 0, "first_plan_clean": 0},
                )
                occ["first_plan_clean"] += row.get("first_window_clean", False)
                if down:
                    key = "first_plan_clean" if row.get("first_window_clean") else "first_plan_occluded"
                    occ[f"down_flips_{key}"] += 1
    return out
