"""The world-model interface the planner and the stages use, and how models are loaded.

Shapes (B = batch, T = history, H = horizon, L = latent size):

* ``encode(frames, proprio)``: frames uint8 (B, T, h, w, 3) at camera size,
  proprio float (B, T, P) or None -> latents float32 (B, T, L). The model
  resizes and normalises inside, after any degradation.
* ``rollout(context, past_actions, actions)``: context (B, T, L); past_actions
  (B, T-1, A) the action blocks that followed the first T-1 history entries;
  actions (B, H, A) the candidate blocks -> predicted latents (B, H, L).
  Actions are normalised (the planner's space); A = frameskip x env action dim.
* ``distance(a, b)``: (..., L) x (..., L) -> (...), the planner's cost; also the
  latent distance of every stage.

A user's model implements the same (``--wm=package.module:factory``).
"""

from __future__ import annotations

import hashlib
import importlib
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np
import torch

from . import registry


@runtime_checkable
class WorldModel(Protocol):
    """What the planner and stages need from a world model."""

    name: str
    history: int
    frameskip: int
    env_action_dim: int
    digest: str  # identifies the weights (e.g. sha256 of the checkpoint file)

    def encode(self, frames: np.ndarray, proprio: np.ndarray | None) -> torch.Tensor: ...

    def rollout(self, context: torch.Tensor, past_actions: torch.Tensor, actions: torch.Tensor) -> torch.Tensor: ...

    def distance(self, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor: ...

    def normalise_actions(self, env_actions: np.ndarray) -> np.ndarray: ...

    def denormalise_actions(self, actions: np.ndarray) -> np.ndarray: ...


class CheckpointError(ValueError):
    """A checkpoint is missing, unreadable or does not fit the architecture it is loaded into."""


def file_digest(path: Path) -> str:
    """sha256 of a file, to identify the weights in reports and caches."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def load_model(spec: str, env: str, checkpoint: str | Path | None = None, device: str = "cpu") -> WorldModel:
    """The model behind ``--wm=spec`` for environment ``env`` (shipped weights unless ``checkpoint``)."""
    factory = registry.added("model", spec)
    module_name, factory_name = "(a pytest_wmrobust_add_models hook)", spec
    if factory is None:
        module_name, _, factory_name = registry.model_factory(spec).partition(":")
        try:
            module = importlib.import_module(module_name)
        except ImportError as err:
            raise ValueError(f"--wm={spec}: cannot import {module_name!r}: {err}") from None
        factory = getattr(module, factory_name, None)
        if factory is None:
            raise ValueError(f"--wm={spec}: module {module_name!r} has no {factory_name!r}")
    try:
        model = factory(env=env, checkpoint=None if checkpoint is None else Path(checkpoint), device=device)
    except CheckpointError:
        raise
    except Exception as err:  # a user's factory may raise anything: name it once, at start
        raise ValueError(
            f"--wm={spec}: {module_name}.{factory_name}(env={env!r}, checkpoint={checkpoint!r}) raised "
            f"{type(err).__name__}: {err}"
        ) from None
    if not isinstance(model, WorldModel):
        missing = [
            a
            for a in (
                "name",
                "history",
                "frameskip",
                "env_action_dim",
                "digest",
                "encode",
                "rollout",
                "distance",
                "normalise_actions",
                "denormalise_actions",
            )
            if not hasattr(model, a)
        ]
        raise ValueError(
            f"--wm={spec}: {factory_name}() returned {type(model).__name__}, which lacks the WorldModel "
            f"interface (missing: {', '.join(missing)})"
        )
    trained = getattr(model, "trained_env", None)
    if trained is not None and trained != env:
        raise CheckpointError(
            f"--wm={spec}: the weights{f' {checkpoint}' if checkpoint else ''} were trained on {trained} "
            f"data, but the run's env is {env}; pass --wm-env {trained}, or weights trained on {env}"
        )
    return model
