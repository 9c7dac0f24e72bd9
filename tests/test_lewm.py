"""The LeWM model: shapes, AdaLN-zero start, SIGReg, checkpoints and stable-worldmodel folders (random weights)."""

import json

import numpy as np
import pytest
import torch

from pytest_wmrobust.models.lewm import load
from pytest_wmrobust.models.lewm.architecture import LeWMConfig, sigreg
from pytest_wmrobust.models.lewm.checkpoint import load_checkpoint, save_checkpoint
from pytest_wmrobust.models.lewm.model import LeWM
from pytest_wmrobust.models.lewm.train import losses
from pytest_wmrobust.planning import CEMPlanner, CEMSettings
from pytest_wmrobust.wm import CheckpointError, WorldModel, load_model

CFG = LeWMConfig(encoder_depth=1, predictor_depth=2, predictor_dim=32, embed_dim=16, projector_hidden=32)


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    return LeWM(CFG).eval()


def frames(b, t, size=224, seed=0):
    return np.random.default_rng(seed).integers(0, 256, (b, t, size, size, 3), dtype=np.uint8)


def test_implements_the_world_model_protocol(model):
    assert isinstance(model, WorldModel) and model.history == 3 and model.frameskip == 5 and model.env_action_dim == 5


def test_encode_and_rollout_shapes(model):
    z = model.encode(frames(2, 3), None)
    assert z.shape == (2, 3, CFG.embed_dim) and z.dtype == torch.float32
    assert model.rollout(z[:1], torch.zeros(1, 2, 25), torch.randn(7, 5, 25)).shape == (7, 5, CFG.embed_dim)


def test_predictor_starts_action_blind_and_learns_to_use_actions(model):
    """AdaLN-zero: with zero gates the untrained predictor ignores the actions; one step of training changes that."""
    z = model.encode(frames(1, 3), None)
    a, b = torch.zeros(1, 3, 25), torch.ones(1, 3, 25)
    assert torch.equal(model.predictor(z, a), model.predictor(z, b))
    trained = LeWM(CFG)
    opt = torch.optim.SGD(trained.parameters(), lr=0.5)
    losses(trained, frames(4, 4, 64), torch.randn(4, 3, 25), 0, torch.Generator().manual_seed(0))["total"].backward()
    opt.step()
    trained.eval()
    z = trained.encode(frames(1, 3), None)
    assert not torch.allclose(trained.predictor(z, a), trained.predictor(z, b))


def test_predictor_is_causal_over_frames(model):
    z = model.encode(frames(1, 3), None)
    changed = z.clone()
    changed[:, 2] += 1.0
    acts = torch.randn(1, 3, 25)
    assert torch.allclose(model.predictor(z, acts)[:, :2], model.predictor(changed, acts)[:, :2], atol=1e-6)


def test_sigreg_is_small_for_gaussian_and_large_for_collapsed_embeddings():
    g = torch.Generator().manual_seed(0)
    gaussian = torch.randn(512, 16, generator=g)
    assert float(sigreg(gaussian, 64, torch.Generator().manual_seed(1))) < 2.0
    assert float(sigreg(torch.zeros(512, 16), 64, torch.Generator().manual_seed(1))) > 50.0
    assert float(sigreg(gaussian * 3, 64, torch.Generator().manual_seed(1))) > 20.0


def test_bad_frames_are_clear(model):
    with pytest.raises(ValueError, match=r"lewm\.encode expects uint8 frames"):
        model.encode(frames(1, 3).astype(np.float32), None)
    with pytest.raises(ValueError, match=r"\(B, T, H, W, 3\)"):
        model.encode(frames(1, 3)[0], None)


def test_checkpoint_round_trip_and_planning(model, tmp_path):
    path = save_checkpoint(model, tmp_path / "m.pt", {"note": "test"})
    loaded = load_checkpoint(path)
    z = model.encode(frames(1, 3), None)
    assert torch.allclose(loaded.encode(frames(1, 3), None), z, atol=2e-3)  # weights stored as float16
    again = load_checkpoint(save_checkpoint(loaded, tmp_path / "again.pt", {}))  # float16 values survive exactly
    assert torch.equal(again.encode(frames(1, 3), None), loaded.encode(frames(1, 3), None))
    assert path.stat().st_size < 0.6 * sum(p.numel() * 4 for p in model.parameters())
    assert loaded.provenance == {"note": "test"}
    assert load_model("lewm", "any", path).digest == loaded.digest
    plan = CEMPlanner(loaded, CEMSettings(samples=16, elites=4, iterations=2)).plan(
        z, torch.zeros(1, 2, 25), z[:, -1], 0
    )
    assert plan.actions.shape == (5, 25)


def test_dinowm_file_is_refused_by_name(tmp_path):
    from pytest_wmrobust.models.dinowm.architecture import DinoWMConfig
    from pytest_wmrobust.models.dinowm.checkpoint import save_checkpoint as save_dinowm
    from pytest_wmrobust.models.dinowm.model import DinoWM

    path = save_dinowm(DinoWM(DinoWMConfig(encoder_depth=1, predictor_depth=1)), tmp_path / "d.pt", {})
    with pytest.raises(
        CheckpointError, match="expected a 'pytest-wmrobust/lewm' checkpoint, found format 'pytest-wmrobust/dinowm'"
    ):
        load_checkpoint(path)
    with pytest.raises(CheckpointError, match="no shipped lewm weights for env 'nowhere'"):
        load(env="nowhere")


def swm_folder(tmp_path, model, config=None, prefix="model.", drop=None):
    folder = tmp_path / "swm"
    folder.mkdir(exist_ok=True)
    (folder / "config.json").write_text(json.dumps(config if config is not None else CFG.to_dict()))
    state = {prefix + k: v for k, v in model.state_dict().items() if k != drop}
    torch.save(state, folder / "weights.pt")
    return folder


def test_stable_worldmodel_folder_loads_when_shapes_match(model, tmp_path):
    with torch.no_grad():
        model.action_std.fill_(2.0)
    try:
        loaded = load_model("lewm", "cube", swm_folder(tmp_path, model))
    finally:
        with torch.no_grad():
            model.action_std.fill_(1.0)
    assert torch.allclose(loaded.encode(frames(1, 3), None), model.encode(frames(1, 3), None))
    assert float(loaded.action_std[0]) == 2.0 and "stable-worldmodel" in loaded.provenance["format"]


def test_stable_worldmodel_folder_errors_name_what_differs(model, tmp_path):
    with pytest.raises(CheckpointError, match=r"needs weights\.pt, which is missing"):
        (tmp_path / "empty").mkdir()
        (tmp_path / "empty" / "config.json").write_text("{}")
        load_checkpoint(tmp_path / "empty")
    with pytest.raises(CheckpointError, match=r"fields \['num_layers'\] are not LeWM config fields"):
        load_checkpoint(swm_folder(tmp_path, model, config={**CFG.to_dict(), "num_layers": 6}))
    with pytest.raises(CheckpointError, match=r"missing \['encoder.cls'\]"):
        load_checkpoint(swm_folder(tmp_path, model, drop="encoder.cls"))
    with pytest.raises(
        CheckpointError,
        match=r"encoder_dim=48.*shape mismatches \['encoder.blocks.0.attn.proj.bias: expected \(48,\), found \(96,\)'",
    ):
        load_checkpoint(swm_folder(tmp_path, model, config={**CFG.to_dict(), "encoder_dim": 48}))
