"""--wm-precision: how it resolves, what bf16 changes in a rollout, and that a run records what it computed in."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pytest_wmrobust import gate, precision, stack
from pytest_wmrobust.settings import RunSettings
from pytest_wmrobust.wm import load_model


class Fp32Only:
    """A user's model without ``compute_in``."""

    name = "mine"
    frameskip, env_action_dim = 5, 5


@pytest.fixture(scope="module")
def dinowm():
    return load_model("dinowm", "scene-drawer")


@pytest.mark.parametrize("amx", [True, False])
def test_auto_is_bf16_exactly_where_the_cpu_has_amx_and_the_model_offers_it(monkeypatch, dinowm, amx):
    monkeypatch.setattr(precision, "has_amx", lambda: amx)
    assert precision.resolve("auto", dinowm, "cpu") == ("bf16" if amx else "fp32")
    assert precision.resolve("auto", dinowm, "cuda:0") == "fp32"
    assert precision.resolve("auto", Fp32Only(), "cpu") == "fp32"
    assert precision.resolve("fp32", dinowm, "cpu") == "fp32"
    assert precision.resolve("bf16", dinowm, "cpu") == "bf16"  # asked for: given, AMX or not


def test_bf16_on_a_model_without_it_and_an_unknown_name_are_clear_errors(dinowm):
    with pytest.raises(ValueError, match=r"--wm-precision=bf16: model 'mine' has no compute_in"):
        precision.resolve("bf16", Fp32Only(), "cpu")
    with pytest.raises(ValueError, match=r"--wm-precision='fp16': allowed auto, fp32, bf16"):
        precision.resolve("fp16", dinowm, "cpu")


@pytest.mark.parametrize("spec,env", [("dinowm", "scene-drawer"), ("lewm", "cube")])
def test_bf16_rollout_is_close_to_fp32_and_encoding_is_untouched(spec, env):
    fp32, bf16 = load_model(spec, env), load_model(spec, env)
    precision.apply(bf16, "bf16")
    assert next(bf16.predictor.parameters()).dtype == torch.bfloat16
    frames = np.random.default_rng(0).integers(0, 256, (1, 3, 64, 64, 3), dtype=np.uint8)
    proprio_dim = getattr(fp32.cfg, "proprio_dim", 0)
    proprio = np.zeros((1, 3, proprio_dim), np.float32) if proprio_dim else None
    context = fp32.encode(frames, proprio)
    assert torch.equal(context, bf16.encode(frames, proprio))
    gen = torch.Generator().manual_seed(0)
    past, actions = torch.randn(1, 2, 25, generator=gen), torch.randn(64, 5, 25, generator=gen)
    a, b = fp32.rollout(context, past, actions), bf16.rollout(context, past, actions)
    assert b.dtype == torch.float32
    spread = (a - a.mean(0)).abs().mean()  # how much candidates differ: bf16's error must be far below it
    assert 0 < (a - b).abs().mean() < 0.1 * spread


def test_a_session_records_and_applies_the_resolved_precision(tmp_path, monkeypatch):
    from pytest_wmrobust.session import WmSession

    monkeypatch.setattr(precision, "has_amx", lambda: True)
    session = WmSession(RunSettings(wm="dinowm", suite=None, seed=0), tmp_path)  # auto
    assert session.numerics["precision"] == "bf16" == session.agent.model.precision
    asked = WmSession(RunSettings(wm="dinowm", suite=None, seed=0, precision="fp32"), tmp_path)
    assert asked.numerics == stack.numerics("cpu", "fp32")
    # the gate's identity check keeps the two apart
    differ = gate.mismatches({"numerics": session.numerics}, {"numerics": asked.numerics})
    assert any("numerics" in d and "bf16" in d for d in differ)


def test_preflight_refuses_bf16_for_a_model_without_it(monkeypatch):
    from pytest_wmrobust import preflight, wm

    monkeypatch.setattr(wm, "load_model", lambda *args: Fp32Only())
    settings = RunSettings(wm="mine.mod:factory", suite=None, seed=0, precision="bf16")
    with pytest.raises(preflight.PreflightError, match="model 'mine' has no compute_in"):
        preflight.models(settings)
    loaded = preflight.models(RunSettings(wm="mine.mod:factory", suite=None, seed=0))
    assert {spec: precision for spec, (_, precision) in loaded.items()} == {"mine.mod:factory": "fp32"}
