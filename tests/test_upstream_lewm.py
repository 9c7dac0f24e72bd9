"""stable-worldmodel LeWM folders written by stable-worldmodel's own code load and agree with its outputs.

The folders under ``tests/upstream/lewm/`` were written by ``tests/upstream/generate_lewm.py`` running
upstream's ``save_pretrained`` and its training callback (``weights.pt`` / ``weights_epoch_1.pt``), under
transformers 4.x and 5.x (the two ViT key-name generations); beside each, upstream's outputs on recorded
inputs (``.npz``) and the metadata (``.json``: upstream commit, versions, the frames' recipe and sha256).
"""

import hashlib
import importlib.util
import json
import pickle
import re
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

from pytest_wmrobust.models.lewm import load
from pytest_wmrobust.models.lewm.model import LeWM
from pytest_wmrobust.models.lewm.upstream import UpstreamLeWM
from pytest_wmrobust.planning import CEMPlanner, CEMSettings
from pytest_wmrobust.wm import CheckpointError, WorldModel, load_model

ROOT = Path(__file__).parent / "upstream" / "lewm"
FOLDERS = ("tf4-weights", "tf4-epoch", "tf5-weights", "tf5-epoch")
TOL = 1e-5  # measured: at most 5e-7 (float32 rounding) on every output below
_spec = importlib.util.spec_from_file_location("generate_lewm", Path(__file__).parent / "upstream" / "generate_lewm.py")
generator = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(generator)  # for the frames' recipe; it imports upstream only when run


def meta(name):
    return json.loads((ROOT / f"{name}.json").read_text())


def reference(name):
    return np.load(ROOT / f"{name}.npz")


def frames(key):
    return generator.frames(*generator.FRAMES[key])[None]


@pytest.fixture(scope="module", params=FOLDERS)
def upstream(request):
    return request.param, load_model("lewm", "cube", ROOT / request.param)


@pytest.mark.parametrize("name", FOLDERS)
def test_fixtures_are_upstream_written_and_unchanged(name):
    m = meta(name)
    assert re.fullmatch(r"[0-9a-f]{40}", m["stable_worldmodel_commit"]) and m["stable_worldmodel_modified_files"] == []
    assert m["transformers"].split(".")[0] == name[2]  # tf4-* by transformers 4.x, tf5-* by 5.x
    assert m["saved_by"] == (
        "save_pretrained" if name.endswith("weights") else "scripts/train/lewm.py SaveCkptCallback"
    )
    files = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted((ROOT / name).iterdir())}
    assert files == m["files"]
    for key, recipe in m["frames"].items():  # the inputs the tests rebuild are the ones upstream saw
        assert hashlib.sha256(frames(key)[0].tobytes()).hexdigest() == recipe["sha256"], key


def test_loads_through_load_model_and_the_package_api(upstream):
    name, model = upstream
    assert isinstance(model, UpstreamLeWM) and isinstance(model, WorldModel)
    assert (model.history, model.frameskip, model.env_action_dim) == (3, 5, 5)
    weights = "weights.pt" if name.endswith("weights") else "weights_epoch_1.pt"
    assert model.provenance["format"] == f"stable-worldmodel LeWM folder (config.json + {weights})"
    assert model.provenance["key_names"].startswith(f"transformers {name[2]}.x")
    assert model.provenance["normalisation"] == "identity (no wmrobust-norms.json)"
    assert "predictor.dropout" in model.provenance["ignored"] and "encoder.pretrained" in model.provenance["ignored"]
    again = load(env="cube", checkpoint=ROOT / name / weights)  # a weights file names its folder too
    assert again.digest == model.digest and torch.equal(
        again.encode(frames("goal"), None), model.encode(frames("goal"), None)
    )


@pytest.mark.parametrize("key", ["embed224", "embed256", "embed160"])
def test_embeddings_match_upstream(upstream, key):
    """224 px frames go in as they are; 256 and 160 px ones are resized (antialiased bilinear) as upstream does."""
    name, model = upstream
    z = model.encode(frames(key), None)
    assert z.shape == (1, len(reference(name)[key]), 8) and z.dtype == torch.float32
    np.testing.assert_allclose(z[0].numpy(), reference(name)[key], rtol=0, atol=TOL)


def context_and_actions(model, ref):
    return (
        model.encode(frames("context"), None),
        torch.from_numpy(ref["action_history"])[None],
        torch.from_numpy(ref["candidates"]),
    )


def test_predictor_and_rollouts_match_upstream(upstream):
    name, model = upstream
    ref = reference(name)
    context, history, candidates = context_and_actions(model, ref)
    np.testing.assert_allclose(context[0].numpy(), ref["rollout_context"], rtol=0, atol=TOL)
    with torch.no_grad():  # teacher-forced: every position of the 3-frame context predicts its successor
        predicted = model.predict(context, torch.cat([history, candidates[:1, :1]], 1))
    np.testing.assert_allclose(predicted[0].numpy(), ref["predict"], rtol=0, atol=TOL)
    rollout = model.rollout(context, history, candidates)
    assert rollout.shape == (4, 5, 8)
    np.testing.assert_allclose(rollout[:, 0].numpy(), ref["rollout"][:, 0], rtol=0, atol=TOL)  # one step
    np.testing.assert_allclose(rollout.numpy(), ref["rollout"], rtol=0, atol=TOL)  # five steps, fed back


def test_planner_costs_match_upstream_and_cem_runs(upstream):
    """The planner's cost of each candidate is upstream's ShootingCostEvaluator(model, GoalMSE()) cost."""
    name, model = upstream
    ref = reference(name)
    context, history, candidates = context_and_actions(model, ref)
    goal = model.encode(frames("goal"), None)
    np.testing.assert_allclose(goal[0].numpy(), ref["goal_emb"], rtol=0, atol=TOL)
    planner = CEMPlanner(model, CEMSettings(samples=8, elites=2, iterations=2))
    costs = planner.score(context, history, goal[:, -1], candidates)
    np.testing.assert_allclose(costs.numpy(), ref["cost"], rtol=0, atol=TOL)
    assert np.ptp(ref["cost"]) > 100 * TOL  # the candidates' costs differ: a wrong model would reorder them
    plan = planner.plan(context, history, goal[:, -1], seed=0)
    assert plan.actions.shape == (5, 25) and np.isfinite(plan.cost)


def test_shipped_cpu_model_is_untouched():
    assert type(load(env="cube")) is LeWM


# -- what is refused -----------------------------------------------------------------------------------------
def copy(tmp_path, name="tf5-weights"):
    return Path(shutil.copytree(ROOT / name, tmp_path / name))


def edit_config(folder, change):
    config = json.loads((folder / "config.json").read_text())
    change(config)
    (folder / "config.json").write_text(json.dumps(config))
    return folder


def test_action_normalisation_from_the_upstream_shape(tmp_path):
    folder = copy(tmp_path)
    plain = load_model("lewm", "cube", folder)
    (folder / "wmrobust-norms.json").write_text(json.dumps({"action_mean": [0.1] * 5, "action_std": [2.0] * 5}))
    model = load_model("lewm", "cube", folder)
    assert model.action_std.shape == (25,) and model.provenance["normalisation"] == "wmrobust-norms.json"
    np.testing.assert_allclose(model.normalise_actions(np.zeros(25)), -0.05, rtol=1e-6)
    assert model.digest != plain.digest  # the cache key follows the normalisation
    (folder / "wmrobust-norms.json").write_text(json.dumps({"action_mean": [0.0] * 3, "action_std": [1.0] * 3}))
    with pytest.raises(CheckpointError, match=r"action_mean has shape \(3,\); allowed \(5,\) .* or \(25,\)"):
        load_model("lewm", "cube", folder)
    (folder / "wmrobust-norms.json").write_text(json.dumps({"action_mean": [0.0] * 5, "action_std": [0.0] * 5}))
    with pytest.raises(CheckpointError, match="action_std must be finite and positive"):
        load_model("lewm", "cube", folder)


def test_weights_file_count(tmp_path):
    folder = copy(tmp_path, "tf4-epoch")
    shutil.copy(folder / "weights_epoch_1.pt", folder / "weights_epoch_2.pt")
    with pytest.raises(
        CheckpointError,
        match=r"holds 2 weights files \['weights_epoch_1.pt', 'weights_epoch_2.pt'\]; "
        r".*--wm-checkpoint .*weights_epoch_2.pt",
    ):
        load_model("lewm", "cube", folder)
    assert load_model("lewm", "cube", folder / "weights_epoch_2.pt").history == 3
    for p in folder.glob("*.pt"):
        p.unlink()
    with pytest.raises(CheckpointError, match="needs its weights file"):
        load_model("lewm", "cube", folder)
    with pytest.raises(CheckpointError, match=r"weights_epoch_9\.pt does not exist"):
        load_model("lewm", "cube", folder / "weights_epoch_9.pt")


def test_config_problems_are_listed_together(tmp_path):
    def change(c):
        c["predictor"]["heads"] = "two"
        del c["predictor"]["depth"]
        c["predictor"]["num_layers"] = 6
        c["encoder"]["hidden_act"] = "relu"
        c["projector"]["norm_fn"] = {"_target_": "torch.nn.InstanceNorm1d", "_partial_": True}
        c["_recursive_"] = False

    with pytest.raises(CheckpointError) as err:
        load_model("lewm", "cube", edit_config(copy(tmp_path), change))
    for part in (
        "predictor.heads: expected int, found 'two'",
        "predictor.depth: missing",
        "predictor.num_layers: not a field this plugin knows",
        "encoder.hidden_act 'relu': only 'gelu'",
        "projector.norm_fn._target_ 'torch.nn.InstanceNorm1d'",
        "config._recursive_: hydra option not supported",
    ):
        assert part in str(err.value), part


def test_other_models_and_unchained_shapes_are_refused(tmp_path):
    pldm = edit_config(copy(tmp_path), lambda c: c.update({"_target_": "stable_worldmodel.wm.pldm.PLDM"}))
    with pytest.raises(
        CheckpointError, match=r"not a stable-worldmodel LeWM: config._target_ 'stable_worldmodel.wm.pldm.PLDM'"
    ):
        load_model("lewm", "cube", pldm)
    shutil.rmtree(pldm)
    odd = edit_config(copy(tmp_path), lambda c: c["action_encoder"].update({"input_dim": 12}))
    with pytest.raises(CheckpointError, match=r"action_encoder\.input_dim 12 is not frameskip x 5"):
        load_model("lewm", "cube", odd)
    shutil.rmtree(odd)
    wide = edit_config(copy(tmp_path), lambda c: c["predictor"].update({"input_dim": 12}))
    with pytest.raises(
        CheckpointError, match=r"the shapes do not chain: predictor\.input_dim 12 != the embedding size 8"
    ):
        load_model("lewm", "cube", wide)


def test_weights_that_do_not_fit_the_config(tmp_path):
    deeper = edit_config(copy(tmp_path), lambda c: c["predictor"].update({"depth": 3}))
    with pytest.raises(CheckpointError, match=r"missing \['predictor.transformer.layers.2.adaLN_modulation.1.bias'"):
        load_model("lewm", "cube", deeper)
    shutil.rmtree(deeper)
    folder = copy(tmp_path)
    state = torch.load(folder / "weights.pt", weights_only=True)
    state["encoder.pooler.dense.weight"] = torch.zeros(8, 8)
    state["encoder.embeddings.position_embeddings"] = torch.zeros(1, 50, 8)
    torch.save(state, folder / "weights.pt")
    with pytest.raises(
        CheckpointError,
        match=r"unexpected \['encoder.pooler.dense.weight'\], shape mismatches "
        r"\['encoder.embeddings.position_embeddings: expected \(1, 257, 8\), found \(1, 50, 8\)'",
    ):
        load_model("lewm", "cube", folder)
    mixed = torch.load(ROOT / "tf5-weights" / "weights.pt", weights_only=True)
    mixed["encoder.encoder.layer.0.intermediate.dense.bias"] = torch.zeros(32)
    torch.save(mixed, folder / "weights.pt")
    with pytest.raises(CheckpointError, match=r"mixes transformers 4\.x .* and 5\.x"):
        load_model("lewm", "cube", folder)


class Plant:
    """Unpickling this would create ``marker``: the side effect a crafted checkpoint would have."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return Path.touch, (Path(self.marker),)


@pytest.mark.filterwarnings("ignore:`torch.jit:DeprecationWarning")  # writing the TorchScript probe
def test_no_file_runs_code(tmp_path):
    marker = tmp_path / "ran"
    folder = copy(tmp_path)
    payload = {"encoder.embeddings.cls_token": torch.zeros(1, 1, 8), "x": Plant(marker)}
    pickle.loads(pickle.dumps(payload))  # the probe is live: a plain unpickler runs it
    assert marker.exists()
    marker.unlink()
    probes = {
        "legacy torch format": lambda p: torch.save(payload, p, _use_new_zipfile_serialization=False),
        "raw pickle": lambda p: p.write_bytes(pickle.dumps(payload)),
        "zip format": lambda p: torch.save(payload, p),
        "TorchScript": lambda p: torch.jit.save(torch.jit.script(torch.nn.Linear(2, 2)), p),
    }
    for what, write in probes.items():
        write(folder / "weights.pt")
        with pytest.raises(CheckpointError, match=r"refused|not a readable state dict") as err:
            load_model("lewm", "cube", folder)
        assert not marker.exists(), what
        assert {
            "legacy torch format": "not torch's zip",
            "raw pickle": "not torch's zip",
            "TorchScript": "TorchScript archive",
            "zip format": "Unsupported global",
        }[what] in str(err.value), what
    with zipfile.ZipFile(folder / "weights.pt", "w") as z:  # a second pickle beside data.pkl
        z.writestr("weights/data.pkl", pickle.dumps({}))
        z.writestr("weights/extra.pkl", pickle.dumps(Plant(marker)))
    with pytest.raises(
        CheckpointError, match=r"holds one pickle, data.pkl; found \['weights/data.pkl', 'weights/extra.pkl'\]"
    ):
        load_model("lewm", "cube", folder)
    assert not marker.exists()


@pytest.mark.slow
def test_a_pytest_run_with_the_upstream_folder(pytester, run_follows_report):
    """``pytest --wm=lewm --wm-checkpoint FOLDER``: the plugin plans with the upstream model and reports it."""
    folder = ROOT / "tf4-weights"
    result = pytester.runpytest_subprocess(
        "-p",
        "no:cacheprovider",
        "--wm=lewm",
        "--suite=sensing",
        f"--wm-checkpoint={folder}",
        "--wm-tasks=1",
        "--wm-conditions=low_light",
        "--wm-profile=smoke",
        "--wm-report=out",
    )
    report = json.loads((pytester.path / "out" / "report.json").read_text())
    run_follows_report(result, report)
    text = json.dumps(report)
    assert load_model("lewm", "cube", folder).digest in text and "GoalMSE" in text
