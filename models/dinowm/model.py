"""DinoWM: the planner-facing wrapper (resize, normalise, encode, roll out, cost) around the networks."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from ..actions import NormalisedActions
from ..pixels import check_frames, to_images
from ..rollout import SlidingRollout, slide
from .architecture import DinoWMConfig, Predictor, make_encoder


class DinoWM(SlidingRollout, NormalisedActions, nn.Module):
    """DINO-WM world model implementing :class:`pytest_wmrobust.wm.WorldModel`."""

    name = "dinowm"
    NORMS = ("action_mean", "action_std", "proprio_mean", "proprio_std")
    action_mean: torch.Tensor  # buffers (register_buffer), declared for the type checker
    action_std: torch.Tensor
    proprio_mean: torch.Tensor
    proprio_std: torch.Tensor
    predictor: Predictor
    provenance: dict  # set by the loader: where the weights came from
    trained_env: str | None  # set by the loader: the env of the training data

    def __init__(self, cfg: DinoWMConfig, norms: dict[str, np.ndarray] | None = None) -> None:
        super().__init__()
        self.cfg = cfg
        self.encoder = make_encoder(cfg)
        self.predictor = Predictor(cfg)
        self.history, self.frameskip = cfg.history, cfg.frameskip
        self.env_action_dim = cfg.action_dim // cfg.frameskip
        self.digest = "untrained"
        norms = norms or {}
        for key, size in (
            ("action_mean", cfg.action_dim),
            ("action_std", cfg.action_dim),
            ("proprio_mean", cfg.proprio_dim),
            ("proprio_std", cfg.proprio_dim),
        ):
            default = np.ones(size) if key.endswith("std") else np.zeros(size)
            self.register_buffer(key, torch.as_tensor(norms.get(key, default), dtype=torch.float32))

    # -- pixels and proprioception in ------------------------------------------------------
    def images(self, frames: np.ndarray) -> torch.Tensor:
        """uint8 (..., h, w, 3) -> float (prod(...), 3, s, s) in [-1, 1] on the model's device."""
        return to_images(frames, self.cfg.image_size, self.action_mean.device)

    def norm_proprio(self, proprio: np.ndarray | None, shape: tuple[int, int]) -> torch.Tensor:
        if proprio is None:
            raise ValueError("dinowm needs proprioception with every frame (pass proprio to encode)")
        p = torch.as_tensor(np.asarray(proprio, np.float32), device=self.action_mean.device).reshape(*shape, -1)
        if p.shape[-1] != self.cfg.proprio_dim:
            raise ValueError(f"dinowm expects proprio of size {self.cfg.proprio_dim}, got {p.shape[-1]}")
        return (p - self.proprio_mean) / self.proprio_std

    # -- the WorldModel interface ------------------------------------------------------------
    @torch.no_grad()
    def encode(self, frames: np.ndarray, proprio: np.ndarray | None) -> torch.Tensor:
        frames = check_frames(self.name, frames)
        b, t = frames.shape[:2]
        tokens = self.encoder(self.images(frames)).reshape(b, t, -1)
        return torch.cat([tokens, self.norm_proprio(proprio, (b, t))], -1)

    def split(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(..., L) -> tokens (..., N, Dt), proprio (..., P)."""
        n, d = self.cfg.tokens, self.cfg.token_dim
        return z[..., : n * d].reshape(*z.shape[:-1], n, d), z[..., n * d :]

    def unroll(self, context: torch.Tensor, past_actions: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """``rollout`` with gradients (training): autoregressive over the horizon, sliding the 3-frame window."""
        return slide(self._next, context, past_actions, actions)

    def _next(self, window: torch.Tensor, actions: torch.Tensor, shared: int) -> torch.Tensor:
        tokens, proprio = self.split(window)
        next_tokens, next_proprio = self.predictor.next_frame(tokens, proprio, actions, shared)
        return torch.cat([next_tokens.flatten(1), next_proprio], -1)

    def next_whole_window(self, window: torch.Tensor, actions: torch.Tensor, shared: int) -> torch.Tensor:
        tokens, proprio = self.split(window)
        next_tokens, next_proprio = self.predictor(tokens, proprio, actions)
        return torch.cat([next_tokens[:, -1].flatten(1), next_proprio[:, -1]], -1)

    @property
    def distance_doc(self) -> str:
        """What ``distance`` is, for reports: the planner's cost, which every stage measures in."""
        return (
            f"MSE over patch latents + alpha x proprioception-embedding MSE, alpha = {self.cfg.alpha:g} "
            "(the planner's cost)"
        )

    def distance(self, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        ta, pa = self.split(a)
        tb, pb = self.split(b)
        return (ta - tb).pow(2).mean((-1, -2)) + self.cfg.alpha * (pa - pb).pow(2).mean(-1)
