"""The DINO-WM model: shapes, cost, checkpoints and their errors (random weights; training is elsewhere)."""

import numpy as np
import pytest
import torch

from pytest_wmrobust.models.dinowm import load
from pytest_wmrobust.models.dinowm.architecture import DinoWMConfig
from pytest_wmrobust.models.dinowm.checkpoint import load_checkpoint, save_checkpoint
from pytest_wmrobust.models.dinowm.model import DinoWM
from pytest_wmrobust.planning import CEMPlanner, CEMSettings
from pytest_wmrobust.wm import CheckpointError, WorldModel

CFG = DinoWMConfig(encoder_depth=1, predictor_depth=1, proprio_dim=4)


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    return DinoWM(CFG).eval()


def frames(b, t, size=224):
    return np.random.default_rng(0).integers(0, 256, (b, t, size, size, 3), dtype=np.uint8)


def test_implements_the_world_model_protocol(model):
    assert isinstance(model, WorldModel) and model.history == 3 and model.frameskip == 5 and model.env_action_dim == 5


def test_encode_and_rollout_shapes(model):
    z = model.encode(frames(2, 3), np.zeros((2, 3, 4)))
    assert z.shape == (2, 3, CFG.latent_size) and z.dtype == torch.float32
    out = model.rollout(z[:1], torch.zeros(1, 2, 25), torch.randn(7, 5, 25))
    assert out.shape == (7, 5, CFG.latent_size)


def test_distance_is_zero_on_itself_and_positive_elsewhere(model):
    z = model.encode(frames(2, 1), np.zeros((2, 1, 4)))[:, 0]
    assert torch.allclose(model.distance(z, z), torch.zeros(2))
    assert float(model.distance(z[:1], z[1:])) > 0


def test_bad_inputs_are_clear(model):
    with pytest.raises(ValueError, match="uint8 frames"):
        model.encode(frames(1, 3).astype(np.float32), np.zeros((1, 3, 4)))
    with pytest.raises(ValueError, match="needs proprioception"):
        model.encode(frames(1, 3), None)
    with pytest.raises(ValueError, match="proprio of size 4, got 5"):
        model.encode(frames(1, 3), np.zeros((1, 3, 5)))


def test_actions_normalise_round_trip(model):
    a = np.random.default_rng(1).uniform(-1, 1, (4, 25)).astype(np.float32)
    assert np.allclose(model.denormalise_actions(model.normalise_actions(a)), a, atol=1e-6)


def test_checkpoint_round_trip_and_planning(model, tmp_path):
    path = save_checkpoint(model, tmp_path / "m.pt", {"note": "test"})
    loaded = load_checkpoint(path)
    z = model.encode(frames(1, 3), np.zeros((1, 3, 4)))
    assert torch.allclose(loaded.encode(frames(1, 3), np.zeros((1, 3, 4))), z)
    assert loaded.provenance == {"note": "test"} and len(loaded.digest) == 64
    assert load(env="any", checkpoint=path).digest == loaded.digest
    plan = CEMPlanner(loaded, CEMSettings(samples=16, elites=4, iterations=2)).plan(
        z, torch.zeros(1, 2, 25), z[:, -1], 0
    )
    assert plan.actions.shape == (5, 25)


def test_checkpoint_errors_name_the_file_and_the_mismatch(model, tmp_path):
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(tmp_path / "missing.pt")
    with pytest.raises(CheckpointError, match="no shipped dinowm weights for env 'nowhere'"):
        load(env="nowhere")
    broken = tmp_path / "broken.pt"
    broken.write_bytes(save_checkpoint(model, tmp_path / "ok.pt", {}).read_bytes()[:500])
    with pytest.raises(CheckpointError, match=r"broken\.pt: not a readable torch checkpoint"):
        load_checkpoint(broken)
    other = tmp_path / "other.pt"
    torch.save({"format": "something-else"}, other)
    with pytest.raises(
        CheckpointError, match="expected a 'pytest-wmrobust/dinowm' checkpoint, found format 'something-else'"
    ):
        load_checkpoint(other)
    blob = torch.load(tmp_path / "ok.pt", weights_only=True)
    blob["config"]["token_dim"] = 16
    torch.save(blob, other)
    with pytest.raises(
        CheckpointError,
        match=r"do not fit the DinoWM architecture.*shape mismatches "
        r".*encoder.head.weight: expected \(16, 96\), found \(32, 96\)",
    ):
        load_checkpoint(other)


def hub_state_dict(cfg):
    """A state dict with torch hub's dinov2 key names and shapes (random values), as a user's file would hold."""
    from pytest_wmrobust.models.dinowm.dinov2 import DinoV2Encoder

    torch.manual_seed(0)
    state = DinoV2Encoder(cfg).state_dict()
    assert {
        "cls_token",
        "pos_embed",
        "mask_token",
        "patch_embed.proj.weight",
        "blocks.0.ls1.gamma",
        "blocks.0.attn.qkv.weight",
        "blocks.0.mlp.fc1.weight",
        "norm.weight",
    } <= set(state)
    return {k: torch.randn_like(v) * 0.02 for k, v in state.items()}


def test_dinov2_state_dict_loads_as_dinowm_encoder(tmp_path):
    from pytest_wmrobust.models.dinowm.dinov2 import DinoV2Config, load_dinov2

    cfg = DinoV2Config(depth=2, dim=64, heads=2)  # ViT-S/14's layout, fewer and narrower layers
    path = tmp_path / "dinov2_vits14.pth"
    torch.save(hub_state_dict(cfg), path)
    encoder = load_dinov2(path, cfg)
    tokens = encoder(torch.zeros(2, 3, 196, 196))
    assert tokens.shape == (2, 196, 64)  # 14 x 14 patch tokens, CLS dropped, as DINO-WM uses them
    wm = DinoWM(
        DinoWMConfig(
            image_size=196,
            patch=14,
            encoder_dim=64,
            encoder_depth=2,
            encoder_heads=2,
            token_dim=64,
            encoder="dinov2",
            predictor_depth=1,
            proprio_dim=4,
        )
    )
    wm.encoder.load_state_dict(encoder.state_dict())
    z = wm.encode(frames(1, 3), np.zeros((1, 3, 4)))
    assert z.shape == (1, 3, 196 * 64 + 4)


def test_dinov2_file_that_differs_is_named(tmp_path):
    from pytest_wmrobust.models.dinowm.dinov2 import DinoV2Config, load_dinov2

    cfg = DinoV2Config(depth=2, dim=64, heads=2)
    state = hub_state_dict(cfg)
    del state["blocks.1.ls2.gamma"]
    torch.save(state, tmp_path / "cut.pth")
    with pytest.raises(
        CheckpointError, match=r"cut.pth: weights do not fit the DinoV2Encoder.*missing \['blocks.1.ls2.gamma'\]"
    ):
        load_dinov2(tmp_path / "cut.pth", cfg)
    torch.save(hub_state_dict(DinoV2Config(depth=2, dim=32, heads=2)), tmp_path / "narrow.pth")
    with pytest.raises(
        CheckpointError, match=r"shape mismatches \['blocks.0.attn.proj.bias: expected \(64,\), found \(32,\)'"
    ):
        load_dinov2(tmp_path / "narrow.pth", cfg)
    with pytest.raises(ValueError, match="token_dim \\(32\\) must equal encoder_dim \\(64\\)"):
        DinoWMConfig(encoder="dinov2", encoder_dim=64, token_dim=32)
