"""The planner's action space: env action blocks standardised by the training data's mean and std."""

from __future__ import annotations

import numpy as np
import torch


class NormalisedActions:
    """Mixin for a model holding ``action_mean`` and ``action_std`` buffers (A = frameskip x env action dim)."""

    action_mean: torch.Tensor
    action_std: torch.Tensor

    def normalise_actions(self, env_actions: np.ndarray) -> np.ndarray:
        """Env action blocks (..., A) in [-1, 1] -> the planner's normalised space."""
        mean, std = self.action_mean.cpu().numpy(), self.action_std.cpu().numpy()
        return ((np.asarray(env_actions, np.float32) - mean) / std).astype(np.float32)

    def denormalise_actions(self, actions: np.ndarray) -> np.ndarray:
        """Normalised blocks (..., A) -> env action blocks, clipped to the env's [-1, 1]."""
        mean, std = self.action_mean.cpu().numpy(), self.action_std.cpu().numpy()
        return np.clip(np.asarray(actions, np.float32) * std + mean, -1.0, 1.0)
