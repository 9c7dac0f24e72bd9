"""What every shipped model's training command shares: windows of episodes, run folders, resuming.

A run folder holds ``<stage>.pt`` per training stage (its latest resumable state, written atomically)
and ``log.jsonl`` (one line per evaluation: step, train and validation loss).
Killing a run and starting the same command again continues where it stopped,
exactly: batches are drawn from per-step seeds and the saved state includes the
torch random state (dropout), so a run in several parts ends with the weights of
a run in one. :func:`fit` is the one loop every stage trains with.
"""

from __future__ import annotations

import io
import json
import time
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from .atomic import write_bytes_atomic
from .data import SETTING_DEFAULTS, Dataset, Episode
from .progress import Progress


@dataclass
class Windows:
    """Batches of frame-skipped windows: frames (B, K, s, s, 3) uint8, proprio (B, K, P), action blocks (B, K-1, A)."""

    episodes: list[Episode]
    frames_per_window: int
    frameskip: int = 5

    def __post_init__(self) -> None:
        span = (self.frames_per_window - 1) * self.frameskip
        self.starts = [(e, i) for e, ep in enumerate(self.episodes) for i in range(len(ep) - span + 1)]
        if not self.starts:
            raise ValueError(f"no episode is long enough for windows of {self.frames_per_window} frames")

    def __len__(self) -> int:
        return len(self.starts)

    def batch(self, rng: np.random.Generator, size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """A random batch: (episode index, window start) pairs, frames, proprio and action blocks."""
        picks = [self.starts[i] for i in rng.integers(0, len(self.starts), size)]
        return self.gather(picks)

    def gather(self, picks: list[tuple[int, int]]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        k, fs = self.frames_per_window, self.frameskip
        frames, proprio, actions = [], [], []
        for e, i in picks:
            ep = self.episodes[e]
            idx = i + fs * np.arange(k)
            frames.append(ep.frames[idx])
            proprio.append(ep.proprio[idx])
            actions.append(np.stack([ep.actions[j : j + fs].reshape(-1) for j in idx[:-1]]))
        return (
            np.asarray(picks),
            np.stack(frames),
            np.stack(proprio).astype(np.float32),
            np.stack(actions).astype(np.float32),
        )


def normalisation(episodes: list[Episode], frameskip: int = 5) -> dict[str, np.ndarray]:
    """Mean and std of action blocks (the env action tiled over the frameskip) and of proprioception."""
    actions = np.concatenate([ep.actions for ep in episodes])
    proprio = np.concatenate([ep.proprio for ep in episodes])
    return {
        "action_mean": np.tile(actions.mean(0), frameskip),
        "action_std": np.tile(actions.std(0) + 1e-6, frameskip),
        "proprio_mean": proprio.mean(0),
        "proprio_std": proprio.std(0) + 1e-6,
    }


def warmup_cosine(lr: float, step: int, steps: int, warmup: int) -> float:
    """The learning rate at ``step``: linear warm-up over ``warmup`` steps, then cosine decay to 0 at ``steps``."""
    return float(lr * min(1.0, (step + 1) / warmup) * 0.5 * (1 + np.cos(np.pi * step / steps)))


def set_lr(opt: torch.optim.Optimizer, lr: float) -> None:
    for group in opt.param_groups:
        group["lr"] = lr


class RunFolder:
    """A training run folder: resumable state, loss log and a progress line."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)

    def load(self, stage: str) -> dict | None:
        """The saved state of ``stage`` (None when starting fresh)."""
        path = self.root / f"{stage}.pt"
        return torch.load(path, weights_only=True) if path.exists() else None

    def save(self, stage: str, state: dict) -> None:
        buf = io.BytesIO()
        torch.save(state, buf)
        write_bytes_atomic(self.root / f"{stage}.pt", buf.getvalue())

    def log(self, stage: str, **values: float) -> None:
        record = {"stage": stage, "time": round(time.time(), 1), **values}
        with open(self.root / "log.jsonl", "a") as f:
            f.write(json.dumps(record) + "\n")

    def history(self, stage: str) -> list[dict]:
        path = self.root / "log.jsonl"
        if not path.exists():
            return []
        return [r for r in map(json.loads, path.read_text().splitlines()) if r["stage"] == stage]


DATA_SETTINGS = ("env", "seed", "noise", "max_steps", "image_size", "hold")


def resolve_precision(asked: str) -> str:
    """A training ``--precision`` (one of ``precision.PRECISIONS``): auto is bf16 autocast where the CPU has AMX
    (``precision.has_amx``; autocast needs nothing of the model), else fp32."""
    from .precision import has_amx

    return ("bf16" if has_amx() else "fp32") if asked == "auto" else asked


def autocast(precision: str) -> torch.autocast | nullcontext:
    """The autocast context of a training precision: bf16 autocast on the CPU, or nothing for fp32."""
    return torch.autocast("cpu", dtype=torch.bfloat16) if precision == "bf16" else nullcontext()


def fit(
    run: RunFolder,
    stage: str,
    steps: int,
    modules: dict[str, nn.Module],
    opt: torch.optim.Optimizer,
    loss_at: Callable[[int], torch.Tensor],
    evaluate: Callable[[], dict[str, float]],
    *,
    lr: float,
    warmup: int,
    precision: str = "fp32",
    clip: float | None = None,
    extra: dict | None = None,
    every: int = 250,
    label: str = "",
) -> dict:
    """Train ``modules`` with ``opt`` on ``loss_at(step)`` up to ``steps``, resuming from ``run``'s state of ``stage``.

    Each step: warm-up-cosine learning rate, the loss under ``precision`` ("fp32" or "bf16" autocast), backward,
    optional gradient clipping, an optimiser step. Every ``every`` steps and at the end: ``evaluate()`` (modules in
    eval mode, no gradients, fp32) into the log, and the state saved atomically: the modules' and optimiser's
    states, step, torch random state, the parts and wall seconds so far, ``extra``. Returns the saved state.
    """
    state = run.load(stage) or {}
    if state and state.get("precision", precision) != precision:
        raise SystemExit(
            f"{run.root}: stage {stage} trained in {state['precision']} so far; resume it in {state['precision']} "
            "(--precision), or start another run folder"
        )
    if state:
        for name, module in modules.items():
            module.load_state_dict(state[name])
        opt.load_state_dict(state["opt"])
        torch.set_rng_state(state["rng"])
    step, seconds, parts = state.get("step", 0), state.get("seconds", 0.0), state.get("parts", 0) + 1
    params = [p for m in modules.values() for p in m.parameters() if p.requires_grad]
    start = time.perf_counter()
    with Progress(steps, "steps", label or stage, done=step) as bar:
        while step < steps:
            set_lr(opt, warmup_cosine(lr, step, steps, warmup))
            for module in modules.values():
                module.train()
            with autocast(precision):
                loss = loss_at(step)
            opt.zero_grad()
            loss.backward()
            if clip is not None:
                torch.nn.utils.clip_grad_norm_(params, clip)
            opt.step()
            step += 1
            if step % every == 0 or step == steps:
                for module in modules.values():
                    module.eval()
                with torch.no_grad():
                    values = evaluate()
                run.log(stage, step=step, train_loss=loss.item(), **values)
                state = {
                    **{name: module.state_dict() for name, module in modules.items()},
                    "opt": opt.state_dict(),
                    "step": step,
                    "rng": torch.get_rng_state(),
                    "parts": parts,
                    "seconds": seconds + time.perf_counter() - start,
                    "precision": precision,
                    **(extra or {}),
                }
                run.save(stage, state)
            bar.update(1, extra=f"loss {loss.item():.4f}")
    return state


def git_commit() -> str:
    """The repository's HEAD commit (``unknown`` outside a checkout), for provenance."""
    import subprocess

    out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=Path(__file__).parent)
    return out.stdout.strip() or "unknown"


def provenance(data: Dataset, train_commands: list[str], evaluation: Path | None, **facts: object) -> dict:
    """What produced a checkpoint: data and its command, training commands, commit, losses, clean success."""
    settings = {k: data.manifest.get(k, SETTING_DEFAULTS.get(k)) for k in DATA_SETTINGS}
    record = {
        "data": settings,
        "data_episodes": len(data.names),
        "data_command": f"python -m pytest_wmrobust.data collect --env {data.env} --episodes {len(data.names)} "
        f"--seed {settings['seed']} --noise {settings['noise']} --image-size {settings['image_size']} "
        f"--hold {settings['hold']}",
        "train_commands": train_commands,
        "commit": git_commit(),
        **facts,
    }
    if evaluation is not None:
        ev = json.loads(evaluation.read_text())
        wins = [r["success"] for r in ev["results"]]
        record["clean_success"] = {
            "rate": sum(wins) / len(wins),
            "successes": sum(wins),
            "tasks": len(wins),
            "planner": ev["settings"],
            "command": ev.get("command", ""),
        }
    return record


def write_provenance(checkpoint: Path, record: dict) -> Path:
    """``<checkpoint>.md`` beside the weights: the provenance record, readable and machine-parsable."""
    from .atomic import write_text_atomic

    lines = [
        f"# Provenance of `{checkpoint.name}`",
        "",
        "Trained here, by this repository's own commands, on data its own",
        "commands collected (no downloaded weights).",
        "",
        "```json",
        json.dumps(record, indent=1),
        "```",
        "",
    ]
    return write_text_atomic(checkpoint.with_suffix(".md"), "\n".join(lines))
