"""The recovery counterfactual (method section 5): restore only the latest history entry, at the same state.

At a task's start state, the planner plans three times with the same seed:
from (a) the degraded window, (b) the degraded window with only its latest
entry restored to the clean record, (c) the clean window. A pair (task) counts
when (a) differs from (c); the restoration "moves toward clean" when (b) is
nearer to (c) than (a) is, by the Euclidean distance of the normalised action
sequences (the first block alone, and the whole sequence).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from .closed_loop import Agent, planning_seed
from .degradations import Condition
from .recordings import RecordedStart
from .sensing import Window
from .tasks import Task


def restore_latest(window: Window, clean: Window) -> Window:
    """``window`` with its latest entry (frame, proprioception, record index) replaced by the clean one's."""
    frames = window.frames.copy()
    frames[-1] = clean.frames[-1]
    proprio = None
    if window.proprio is not None:
        if clean.proprio is None:
            raise ValueError("the degraded window has proprioception but the clean one has none to restore from")
        proprio = window.proprio.copy()
        proprio[-1] = clean.proprio[-1]
    indices = (*window.indices[:-1], clean.indices[-1])
    return dataclasses.replace(window, frames=frames, proprio=proprio, indices=indices)


def counterfactual(
    agent: Agent, task: Task | RecordedStart, condition: Condition, run_seed: int, goal: torch.Tensor
) -> dict:
    """Plans (a) degraded, (b) latest restored, (c) clean at the start state, and how far (a), (b) are from (c)."""
    stream, log = agent.start(task, condition, run_seed)
    degraded, clean = stream.planning_window(), stream.clean_window()
    restored = restore_latest(degraded, clean)
    seed = planning_seed(run_seed, task, 0)
    past = agent.past_actions(clean, log)
    plans = {
        name: agent.planner.plan(agent.context(w), past, goal, seed).actions
        for name, w in (("degraded", degraded), ("restored", restored), ("clean", clean))
    }
    first = {k: float(np.linalg.norm(plans[k][0] - plans["clean"][0])) for k in ("degraded", "restored")}
    whole = {k: float(np.linalg.norm(plans[k] - plans["clean"])) for k in ("degraded", "restored")}
    return {
        "task": task.id,
        "latest_corrupted": bool(degraded.corrupted[-1]),
        "corrupted": list(degraded.corrupted),
        "counts": whole["degraded"] > 0,
        "first_degraded": first["degraded"],
        "first_restored": first["restored"],
        "sequence_degraded": whole["degraded"],
        "sequence_restored": whole["restored"],
        "toward_clean": whole["restored"] < whole["degraded"],
    }


def summarise(pairs: list[dict]) -> dict:
    """Counts and median relative decreases of the distance to the clean plan over the pairs that count."""
    counted = [p for p in pairs if p["counts"]]

    def decrease(key: str) -> float:
        rel = [
            (p[f"{key}_degraded"] - p[f"{key}_restored"]) / p[f"{key}_degraded"]
            for p in counted
            if p[f"{key}_degraded"] > 0
        ]
        return float(np.median(rel)) if rel else float("nan")

    toward = sum(p["toward_clean"] for p in counted)
    return {
        "pairs": len(counted),
        "tasks": len(pairs),
        "toward_clean": toward,
        "toward_clean_fraction": toward / len(counted) if counted else float("nan"),
        "median_decrease_first_action": decrease("first"),
        "median_decrease_sequence": decrease("sequence"),
    }
