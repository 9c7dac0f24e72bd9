"""A DINO-WM run folder and DINOv2 weights written by the upstream code, and upstream's own outputs for fixed inputs.

``tests/upstream/dinowm`` was made by ``tests/upstream/generate_dinowm.py`` (DINO-WM's ``train.py`` and
accelerate, DINOv2's hub builder; commits in its ``meta.json``). Each comparison also checks that the reference
tells the upstream behaviour from the one this project had before (so the test can fail).
"""

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from pytest_wmrobust.models.dinowm import official
from pytest_wmrobust.models.dinowm.dinov2 import DinoV2Config, DinoV2Encoder, load_dinov2
from pytest_wmrobust.models.pixels import dinowm_images, to_images
from pytest_wmrobust.models.rollout import slide
from pytest_wmrobust.planning import CEMPlanner
from pytest_wmrobust.wm import CheckpointError, WorldModel, load_model

HERE = Path(__file__).parent / "upstream" / "dinowm"
RUN, DINOV2 = HERE / "run", HERE / "dinov2_tiny.pth"
META = json.loads((HERE / "meta.json").read_text())
TOL = 1e-5


@pytest.fixture(scope="module")
def ref():
    return np.load(HERE / "reference.npz")


@pytest.fixture(scope="module")
def model():
    return official.load_run_folder(RUN, DINOV2)


@pytest.fixture(scope="module")
def latents(model, ref):
    return model.encode(ref["frames"], ref["proprio"])


def maxdiff(a, b) -> float:
    return float((torch.as_tensor(a) - torch.as_tensor(b)).detach().abs().max())


def old_position(encoder: DinoV2Encoder, side: int) -> torch.Tensor:
    """The position resize this project had before: ``size=(side, side)`` instead of the hub's scale factor."""
    g = encoder.cfg.pos_grid
    grid = encoder.pos_embed[:, 1:].reshape(1, g, g, -1).permute(0, 3, 1, 2)
    grid = F.interpolate(grid, size=(side, side), mode="bicubic", align_corners=False)
    return torch.cat([encoder.pos_embed[:, :1], grid.permute(0, 2, 3, 1).reshape(1, side * side, -1)], 1)


def test_the_fixture_records_the_upstream_commits_that_wrote_it():
    for repo in ("dino_wm", "dinov2"):
        commit = META["upstream"][repo]["commit"]
        assert len(commit) == 40 and set(commit) <= set("0123456789abcdef"), repo


def test_the_run_folder_loads_through_the_python_api(monkeypatch):
    monkeypatch.setenv("WMROBUST_DINOV2", str(DINOV2))
    model = load_model("dinowm", "scene-drawer", checkpoint=RUN)
    assert isinstance(model, WorldModel) and (model.history, model.frameskip, model.env_action_dim) == (3, 5, 5)
    assert model.provenance["epoch"] == 1 and model.provenance["ignored"] == ["predictor_optimizer"]
    assert model.provenance["normalisation"] == "wmrobust-norms.json"
    assert "accelerate" not in sys.modules  # its optimizer records were read as inert records, nothing imported


def test_accelerate_optimizer_records_are_inert():
    blob = torch.load(
        RUN / "checkpoints" / "model_latest.pth", pickle_module=official.RestrictedPickle, weights_only=False
    )
    record = blob["predictor_optimizer"]
    assert isinstance(record, official.Pickled) and record.qualname == "accelerate.optimizer.AcceleratedOptimizer"
    assert type(record.state["optimizer"]).qualname == "torch.optim.adamw.AdamW"
    assert "accelerate" not in sys.modules


def test_dinov2_shapes_are_read_off_the_hub_state_dict(model):
    assert model.encoder.cfg == DinoV2Config(
        image_size=224, patch=14, dim=64, depth=1, heads=1, mlp_ratio=1.0, pos_grid=16
    )


@pytest.mark.parametrize("px", [98, 56])
def test_dinov2_patch_tokens_match_upstream(model, ref, px):
    x = (torch.from_numpy(ref["image"]).permute(2, 0, 1)[None] / 255.0 - 0.5) / 0.5
    with torch.no_grad():
        tokens = model.encoder(x[..., :px, :px])
    assert maxdiff(tokens, ref[f"dinov2_tokens_{px}"]) < TOL
    side = px // 14
    assert maxdiff(model.encoder.position(side), old_position(model.encoder, side)) > 1e-3


@pytest.mark.parametrize("side", [4, 7, 14, 16])
def test_position_embedding_interpolation_matches_upstream_on_the_hub_grid(side):
    pos = np.load(HERE / "pos37.npz")
    encoder = DinoV2Encoder(DinoV2Config(dim=4, depth=0, heads=1, pos_grid=37))
    with torch.no_grad():
        encoder.pos_embed.copy_(torch.from_numpy(pos["pos_embed"]))
        assert maxdiff(encoder.position(side), pos[f"side_{side}"]) < 1e-6
        assert maxdiff(old_position(encoder, side), pos[f"side_{side}"]) > 1e-3


def test_preprocessing_matches_upstream(ref):
    images = dinowm_images(ref["frames"][0, :1], img_size=64, encoder_size=56)
    assert maxdiff(images, ref["encoder_input_0"]) < 1e-6
    assert maxdiff(to_images(ref["frames"][0, :1], 56), ref["encoder_input_0"]) > 1e-2  # the shipped models' way


def test_encode_matches_upstream(model, ref, latents):
    z = latents.reshape(1, 4, model.shapes.patches, -1)
    assert maxdiff(z[..., :64], ref["encode_visual"]) < TOL
    assert maxdiff(z[..., 64:], torch.from_numpy(ref["encode_proprio"])[:, :, None].expand_as(z[..., 64:])) < TOL


@pytest.mark.parametrize("steps", [1, 5])
def test_rollouts_match_upstream_at_every_step(model, ref, latents, steps):
    actions = torch.from_numpy(ref["actions"])[:2]
    predicted = model.rollout(latents[:, :3], actions[:, :2], actions[:, 2 : 2 + steps])
    upstream = torch.from_numpy(ref[f"rollout_{steps}"])
    assert maxdiff(predicted.reshape(upstream.shape), upstream) < TOL
    if steps == 5:  # feeding patch 0's predicted proprio back to every patch (as before) drifts after the first step

        def patch0(window, acts, shared):
            z = model._next(window, acts, shared).reshape(2, model.shapes.patches, -1).clone()
            z[:, :, 64:] = z[:, :1, 64:]
            return z.flatten(1)

        with torch.no_grad():
            drifted = slide(patch0, latents[:, :3], actions[:, :2], actions[:, 2:]).reshape(upstream.shape)
        visual = drifted[..., :64] - upstream[..., :64]
        assert visual[:, 0].abs().max() < TOL and visual[:, 1:].abs().max() > 1e-3


@pytest.mark.parametrize("alpha", [1.0, 0.1])
def test_planner_costs_match_upstream_objective(ref, latents, alpha):
    model = official.load_run_folder(RUN, DINOV2)
    model.alpha = alpha
    actions = torch.from_numpy(ref["actions"])
    costs = CEMPlanner(model).score(latents[:, :3], actions[:1, :2], latents[:, 3], actions[:, 2:])
    upstream = ref[f"objective_alpha{alpha:g}"]
    assert maxdiff(costs, upstream) < TOL
    assert costs.argsort().tolist() == np.argsort(upstream).tolist()


def test_norms_in_upstream_shape_expand_over_the_frameskip_block(model):
    norms = json.loads((RUN / "wmrobust-norms.json").read_text())
    assert len(norms["action_mean"]) == 5 and len(norms["proprio_mean"]) == 6
    assert np.allclose(model.action_mean.numpy(), np.tile(norms["action_mean"], 5))
    assert np.allclose(model.action_std.numpy(), np.tile(norms["action_std"], 5))
    block = np.random.default_rng(0).uniform(-1, 1, (2, 25)).astype(np.float32)
    assert np.allclose(model.denormalise_actions(model.normalise_actions(block)), block, atol=1e-6)


@pytest.fixture
def run_copy(tmp_path):
    folder = tmp_path / "run"
    shutil.copytree(RUN, folder)
    return folder


@pytest.mark.parametrize(
    "edit, messages",
    [
        ({"action_mean": [0.0] * 3}, ["action_mean: shape (3,), allowed (5,) or (25,)"]),
        ({"proprio_std": [1.0] * 5 + [0.0]}, ["proprio_std: [1.0, 1.0, 1.0, 1.0, 1.0, 0.0] has entries that are not"]),
        ({"action_scale": 2.0, "proprio_mean": None}, ["unknown key 'action_scale'", "no proprio_mean"]),
    ],
)
def test_norms_of_another_shape_are_refused_at_load(run_copy, edit, messages):
    norms = {**json.loads((run_copy / "wmrobust-norms.json").read_text()), **edit}
    (run_copy / "wmrobust-norms.json").write_text(json.dumps({k: v for k, v in norms.items() if v is not None}))
    with pytest.raises(CheckpointError) as err:
        official.load_run_folder(run_copy, DINOV2)
    assert all(m in str(err.value) for m in messages), str(err.value)


def test_a_folder_whose_fields_and_shapes_do_not_fit_gets_them_all_listed(run_copy):
    text = (run_copy / "hydra.yaml").read_text()
    text = (
        text.replace("num_hist: 3", "num_hist: 4")
        .replace("  heads: 2", "  heads: 3")
        .replace("concat_dim: 1", "concat_dim: 0")
    )
    (run_copy / "hydra.yaml").write_text(text)
    with pytest.raises(CheckpointError) as err:
        official.load_run_folder(run_copy, DINOV2)
    for message in (
        "concat_dim: 0 (action and proprio as extra tokens) is not supported; 1 is",
        "predictor.pos_embedding covers 48 tokens, but num_hist 4 x (img_size 64 // 16)^2 patches = 64",
        "to_qkv has 48 rows, not 3 x predictor.heads 3 x dim_head 8",
    ):
        assert message in str(err.value), str(err.value)


def test_a_dinov2_of_another_width_is_named(run_copy, tmp_path):
    torch.save(DinoV2Encoder(DinoV2Config(dim=128, depth=1, heads=2, pos_grid=16)).state_dict(), tmp_path / "wide.pth")
    with pytest.raises(CheckpointError, match=r"predictor width 84 != DINOv2 width 128 \+ action embedding 10"):
        official.load_run_folder(run_copy, tmp_path / "wide.pth")


def test_dinov2_layouts_this_encoder_lacks_are_named(tmp_path):
    state = DinoV2Encoder(DinoV2Config(dim=64, depth=1, heads=1, pos_grid=16)).state_dict()
    torch.save({**state, "register_tokens": torch.zeros(1, 4, 64)}, tmp_path / "reg.pth")
    with pytest.raises(CheckpointError, match=r"registers \(the dinov2_vit\*14_reg models\)"):
        load_dinov2(tmp_path / "reg.pth")


@pytest.mark.slow  # starts pytest with the plugin, the renderer and the model
def test_pytest_runs_with_the_upstream_run_folder(pytester, monkeypatch, run_follows_report):
    monkeypatch.setenv("WMROBUST_DINOV2", str(DINOV2))
    result = pytester.runpytest_subprocess(
        "-p",
        "no:cacheprovider",
        "--wm=dinowm",
        "--wm-checkpoint",
        str(RUN),
        "--suite=sensing",
        "--wm-tasks=1",
        "--wm-conditions=low_light",
        "--wm-profile=smoke",
        f"--wm-cache={pytester.path / 'cache'}",
        "--wm-report=out",
    )
    out = result.stdout.str() + result.stderr.str()
    run_follows_report(result, json.loads((pytester.path / "out" / "report.json").read_text()))
    assert "Traceback" not in out and "INTERNALERROR" not in out and "refused" not in out
    result.stdout.fnmatch_lines(["*clean runs computed 1, reused 0*", "*alpha x MSE of patch 0's proprioception*"])
