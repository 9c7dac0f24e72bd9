"""Autoregressive rollout over a sliding history window, shared by the shipped models."""

from __future__ import annotations

from collections.abc import Callable

import torch

NextLatent = Callable[[torch.Tensor, torch.Tensor, int], torch.Tensor]


def slide(
    predict_next: NextLatent, context: torch.Tensor, past_actions: torch.Tensor, actions: torch.Tensor
) -> torch.Tensor:
    """Latents (B, H, L) after each of ``actions`` (B, H, A), starting from ``context`` (1 or B, T, L).

    ``predict_next(window (B, T, L), window_actions (B, T, A), shared) -> (B, L)`` predicts the latent that
    follows the window; each prediction joins the window and its oldest entry drops out. ``shared`` says how many
    leading frames of the window (with their actions) are the same in every batch entry: the context's, while a
    single context and its past actions are broadcast to every candidate. A model may compute those once.
    """
    b = actions.shape[0]
    broadcast = context.shape[0] == 1 and past_actions.shape[0] == 1
    window = context.expand(b, -1, -1) if context.shape[0] == 1 else context
    acts = past_actions.expand(b, -1, -1) if past_actions.shape[0] == 1 else past_actions
    out = []
    for h in range(actions.shape[1]):
        acts = torch.cat([acts, actions[:, h : h + 1]], 1)
        nxt = predict_next(window, acts, max(0, window.shape[1] - 1 - h) if broadcast else 0)
        out.append(nxt)
        window = torch.cat([window[:, 1:], nxt[:, None]], 1)
        acts = acts[:, 1:]
    return torch.stack(out, 1)
