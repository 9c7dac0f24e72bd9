"""Autoregressive rollout over a sliding history window, shared by the shipped models, in fp32 or bf16."""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn

DTYPES = {"fp32": torch.float32, "bf16": torch.bfloat16}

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


class SlidingRollout:
    """``rollout`` for a model with an ``unroll`` and a ``predictor`` network, in the precision ``compute_in`` set.

    In bf16 the predictor's weights are cast once and the rollout's inputs on entry; the predicted latents come
    back as fp32, so costs and every stage are computed in fp32 either way.
    """

    predictor: nn.Module
    precision: str = "fp32"

    def unroll(self, context: torch.Tensor, past_actions: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """The model's rollout with gradients (training), in the predictor's dtype."""
        raise NotImplementedError

    def compute_in(self, precision: str) -> None:
        """Roll out in ``precision`` ("fp32" or "bf16") from now on."""
        if precision not in DTYPES:
            raise ValueError(f"precision {precision!r}: allowed {', '.join(DTYPES)}")
        self.predictor.to(DTYPES[precision])
        self.precision = precision

    def next_whole_window(self, window: torch.Tensor, actions: torch.Tensor, shared: int) -> torch.Tensor:
        """The predictor run over the whole window, as in training, keeping the last frame (``shared`` unused)."""
        raise NotImplementedError

    @torch.no_grad()
    def rollout(self, context: torch.Tensor, past_actions: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        dtype = DTYPES[self.precision]
        return self.unroll(context.to(dtype), past_actions.to(dtype), actions.to(dtype)).float()

    @torch.no_grad()
    def reference_rollout(
        self, context: torch.Tensor, past_actions: torch.Tensor, actions: torch.Tensor
    ) -> torch.Tensor:
        """``rollout`` the way training runs the predictor: the whole window at every step, nothing shared. The
        same arithmetic summed in another order (``rollout`` must agree with it to float rounding), and slower:
        the yardstick for tests and benchmarks."""
        dtype = DTYPES[self.precision]
        out = slide(self.next_whole_window, context.to(dtype), past_actions.to(dtype), actions.to(dtype))
        return out.float()
