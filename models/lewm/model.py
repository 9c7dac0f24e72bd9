"""LeWM: the planner-facing wrapper (resize, normalise, encode, roll out, cost) around the networks."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from ..actions import NormalisedActions
from ..pixels import check_frames, to_images
from ..rollout import SlidingRollout, slide
from .architecture import Encoder, LeWMConfig, Predictor


class LeWM(SlidingRollout, NormalisedActions, nn.Module):
    """LeWM world model implementing :class:`pytest_wmrobust.wm.WorldModel` (pixels only, no proprioception)."""

    name = "lewm"
    NORMS = ("action_mean", "action_std")
    action_mean: torch.Tensor  # buffers (register_buffer), declared for the type checker
    action_std: torch.Tensor
    predictor: Predictor
    provenance: dict  # set by the loader: where the weights came from
    trained_env: str | None  # set by the loader: the env of the training data

    def __init__(self, cfg: LeWMConfig, norms: dict[str, np.ndarray] | None = None) -> None:
        super().__init__()
        self.cfg = cfg
        self.encoder = Encoder(cfg)
        self.predictor = Predictor(cfg)
        self.history, self.frameskip = cfg.history, cfg.frameskip
        self.env_action_dim = cfg.action_dim // cfg.frameskip
        self.digest = "untrained"
        norms = norms or {}
        self.register_buffer(
            "action_mean", torch.as_tensor(norms.get("action_mean", np.zeros(cfg.action_dim)), dtype=torch.float32)
        )
        self.register_buffer(
            "action_std", torch.as_tensor(norms.get("action_std", np.ones(cfg.action_dim)), dtype=torch.float32)
        )

    def embed(self, frames: np.ndarray) -> torch.Tensor:
        """uint8 (B, T, h, w, 3) -> (B, T, D), with gradients (training)."""
        b, t = frames.shape[:2]
        return self.encoder(to_images(frames, self.cfg.image_size, self.action_mean.device)).reshape(b, t, -1)

    # -- the WorldModel interface ------------------------------------------------------------
    @torch.no_grad()
    def encode(self, frames: np.ndarray, proprio: np.ndarray | None = None) -> torch.Tensor:
        """Frames (B, T, h, w, 3) uint8 -> embeddings (B, T, D); ``proprio`` is accepted, unused (LeWM sees pixels)."""
        return self.embed(check_frames(self.name, frames))

    def unroll(self, context: torch.Tensor, past_actions: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """``rollout`` with gradients (training)."""
        return slide(self.predictor.next_embedding, context, past_actions, actions)

    def next_whole_window(self, window: torch.Tensor, actions: torch.Tensor, shared: int) -> torch.Tensor:
        return self.predictor(window, actions)[:, -1]

    @property
    def distance_doc(self) -> str:
        """What ``distance`` is, for reports: the planner's cost, which every stage measures in."""
        return "MSE over the projected CLS embedding (the planner's cost)"

    def distance(self, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        return (a - b).pow(2).mean(-1)
