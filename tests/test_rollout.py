"""The planning rollout (shared context frames once, the last block for the last frame only) against the whole
window run through the predictor as trained, for both shipped architectures."""

from __future__ import annotations

import pytest
import torch

from pytest_wmrobust.models.dinowm.architecture import DinoWMConfig
from pytest_wmrobust.models.dinowm.model import DinoWM
from pytest_wmrobust.models.lewm.architecture import LeWMConfig
from pytest_wmrobust.models.lewm.model import LeWM
from pytest_wmrobust.models.rollout import slide

TOL = 1e-5  # relative to the largest latent: float reordering only, the same products summed in another order


def randomised(model):
    """Untrained weights are degenerate (LeWM's gates start at zero): give every parameter a random value."""
    gen = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for p in model.parameters():
            p.copy_(torch.randn(p.shape, generator=gen) * 0.1)
    return model.eval()


@pytest.fixture(params=["dinowm", "lewm"])
def model(request):
    return randomised(DinoWM(DinoWMConfig()) if request.param == "dinowm" else LeWM(LeWMConfig()))


@pytest.mark.parametrize("batched_context", [False, True], ids=["one-context", "per-candidate-context"])
def test_rollout_equals_the_whole_window_forward(model, batched_context):
    gen = torch.Generator().manual_seed(1)
    b, a = 7, model.frameskip * model.env_action_dim
    latent = model.cfg.latent_size
    context = torch.randn(b if batched_context else 1, model.history, latent, generator=gen)
    past = torch.randn(b if batched_context else 1, model.history - 1, a, generator=gen)
    actions = torch.randn(b, 5, a, generator=gen)
    with torch.no_grad():
        fast = model.rollout(context, past, actions)
        reference = model.reference_rollout(context, past, actions)
    assert fast.shape == reference.shape == (b, 5, latent)
    assert (fast - reference).abs().max() < TOL * reference.abs().max()
    # the candidates differ, so their predictions must too: the check above is not comparing constants
    assert (reference[0] - reference[1]).abs().max() > 1e-2


def test_slide_tells_the_model_which_frames_are_shared():
    seen = []

    def next_latent(window, actions, shared):
        seen.append(shared)
        if shared:  # what it promises: the leading frames and their actions are the same in every entry
            assert torch.equal(window[:, :shared], window[:1, :shared].expand(window.shape[0], -1, -1))
            assert torch.equal(actions[:, :shared], actions[:1, :shared].expand(actions.shape[0], -1, -1))
        return window[:, -1] + actions[:, -1, :1]

    context, past = torch.randn(1, 3, 4), torch.randn(1, 2, 2)
    slide(next_latent, context, past, torch.randn(5, 4, 2))
    assert seen == [2, 1, 0, 0]
    seen.clear()
    slide(next_latent, context.expand(5, -1, -1).clone(), past, torch.randn(5, 4, 2))
    assert seen == [0, 0, 0, 0]  # a context per candidate: nothing is known to be shared
