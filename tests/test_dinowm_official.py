"""Official DINO-WM run folders: pickled modules read by the restricted unpickler into this project's layout.

The files are built here with the official structure: the module classes are
pickled under the official names (``models.vit.ViTPredictor``,
``models.proprio.ProprioceptiveEmbedding``, ...), with an optimizer beside them,
so that payloads can be planted in every container form. Files written by the
upstream code itself are tested in ``test_upstream_dinowm.py``.
"""

import os
import pickle
import sys
import types

import numpy as np
import pytest
import torch

from pytest_wmrobust.models import dinowm
from pytest_wmrobust.models.dinowm import official
from pytest_wmrobust.models.dinowm.dinov2 import DinoV2Config, DinoV2Encoder
from pytest_wmrobust.wm import CheckpointError, WorldModel

SMALL = DinoV2Config(depth=1, dim=32, heads=2)
NAMES = {
    "models.vit": {
        "ViTPredictor": official.ViTPredictor,
        "Transformer": official._Transformer,
        "Attention": official._Attention,
        "FeedForward": official._FeedForward,
    },
    "models.proprio": {"ProprioceptiveEmbedding": official.ProprioceptiveEmbedding},
}


@pytest.fixture
def official_names(monkeypatch):
    """Make the layout classes pickle under the official module and class names."""
    monkeypatch.setitem(sys.modules, "models", types.ModuleType("models"))
    saved = []
    for module, classes in NAMES.items():
        mod = types.ModuleType(module)
        monkeypatch.setitem(sys.modules, module, mod)
        for name, cls in classes.items():
            setattr(mod, name, cls)
            saved.append((cls, cls.__module__, cls.__qualname__))
            cls.__module__, cls.__qualname__ = module, name
    yield
    for cls, module, qualname in saved:
        cls.__module__, cls.__qualname__ = module, qualname


def run_folder(tmp_path, official_names, extra=None):
    torch.manual_seed(0)
    dim = SMALL.dim + 10 + 10
    predictor = official.ViTPredictor(patches=196, frames=3, dim=dim, depth=2, heads=2, dim_head=16, mlp=64)
    action, proprio = official.ProprioceptiveEmbedding(25, 10), official.ProprioceptiveEmbedding(6, 10)
    for m in (predictor, action, proprio):
        for p in m.parameters():
            p.data.normal_(0, 0.05)
    folder = tmp_path / "run"
    (folder / "checkpoints").mkdir(parents=True)
    (folder / "hydra.yaml").write_text(
        "env:\n  name: scene\nimg_size: 224\nframeskip: 5\nnum_hist: 3\nconcat_dim: 1\n"
        "predictor:\n  heads: 2\n  dim_head: 16\n"
    )
    blob = {
        "epoch": 100,
        "predictor": predictor,
        "action_encoder": action,
        "proprio_encoder": proprio,
        "decoder": None,
        "predictor_optimizer": torch.optim.AdamW(predictor.parameters()),
        **(extra or {}),
    }
    torch.save(blob, folder / "checkpoints" / "model_latest.pth")
    torch.save(DinoV2Encoder(SMALL).state_dict(), folder / "dinov2.pth")
    return folder, predictor


def test_an_official_run_folder_loads_into_a_world_model(tmp_path, official_names):
    folder, predictor = run_folder(tmp_path, official_names)
    model = official.load_run_folder(folder, folder / "dinov2.pth", dinov2_cfg=SMALL)
    assert isinstance(model, WorldModel) and model.history == 3 and model.frameskip == 5 and model.env_action_dim == 5
    for k, v in predictor.state_dict().items():
        assert torch.equal(model.predictor.state_dict()[k], v), k
    frames = np.random.default_rng(0).integers(0, 256, (1, 3, 224, 224, 3), dtype=np.uint8)
    z = model.encode(frames, np.zeros((1, 3, 6)))
    assert z.shape == (1, 3, 196 * (SMALL.dim + 10))  # each patch: its token and its proprio embedding
    assert model.rollout(z, torch.zeros(1, 2, 25), torch.randn(4, 5, 25)).shape == (4, 5, 196 * (SMALL.dim + 10))
    assert model.provenance["epoch"] == 100 and "identity" in model.provenance["normalisation"]


def test_a_checkpoint_that_would_run_code_is_refused_by_name(tmp_path, official_names):
    class Exploit:
        def __reduce__(self):
            return (os.system, ("touch " + str(tmp_path / "pwned"),))

    folder, _ = run_folder(tmp_path, official_names, extra={"note": Exploit()})
    with pytest.raises(CheckpointError, match=r"refused: global (posix|os)\.system is not allowed"):
        official.load_run_folder(folder, folder / "dinov2.pth", dinov2_cfg=SMALL)
    assert not (tmp_path / "pwned").exists()


def test_scaler_and_device_records_load_inert(tmp_path, official_names):
    folder, _ = run_folder(
        tmp_path, official_names, extra={"scaler": torch.amp.GradScaler("cpu"), "device": torch.device("cpu")}
    )
    model = official.load_run_folder(folder, folder / "dinov2.pth", dinov2_cfg=SMALL)
    assert model.provenance["ignored"] == ["decoder", "device", "predictor_optimizer", "scaler"]


def test_a_call_under_an_inert_prefix_runs_nothing(tmp_path, official_names, monkeypatch):
    """A record class under ``accelerate.`` is called with a payload's arguments: it keeps them and does nothing."""
    target = tmp_path / "planted"
    for name in ("accelerate", "accelerate.commands", "accelerate.commands.launch"):
        monkeypatch.setitem(sys.modules, name, types.ModuleType(name))
    launch = sys.modules["accelerate.commands.launch"]
    launch.launch_command = lambda path: open(path, "w").close()
    launch.launch_command.__module__, launch.launch_command.__qualname__ = launch.__name__, "launch_command"

    class Call:
        def __reduce__(self):
            return (launch.launch_command, (str(target),))

    folder, _ = run_folder(tmp_path, official_names, extra={"predictor_optimizer": Call()})
    official.load_run_folder(folder, folder / "dinov2.pth", dinov2_cfg=SMALL)
    assert not target.exists()
    pickle.loads(pickle.dumps(Call()))  # the payload is live: a plain unpickler runs it
    assert target.exists()


def test_missing_parts_are_named(tmp_path, official_names):
    folder, _ = run_folder(tmp_path, official_names)
    with pytest.raises(CheckpointError, match="needs DINOv2 ViT-S/14 weights"):
        dinowm.load("scene-drawer", folder)
    (folder / "hydra.yaml").unlink()
    with pytest.raises(CheckpointError, match=r"needs hydra\.yaml, which is missing"):
        official.load_run_folder(folder, folder / "dinov2.pth", dinov2_cfg=SMALL)


class _Plant:
    """A pickle payload that creates a file when unpickled (the side effect each probe checks for)."""

    def __init__(self, target):
        self.target = str(target)

    def __reduce__(self):
        return (open, (self.target, "w"))


def _legacy_raw(path, target):
    with open(path, "wb") as f:
        pickle.dump(_Plant(target), f)


def _legacy_torch(path, target):
    torch.save({"predictor": _Plant(target)}, path, _use_new_zipfile_serialization=False)


def _legacy_sys_info(path, target):
    """torch's legacy layout: magic number, protocol, then a sys_info record, each unpickled by torch itself."""
    with open(path, "wb") as f:
        pickle.dump(0x1950A86A20F9469CFC6C, f)
        pickle.dump(1001, f)
        pickle.dump(_Plant(target), f)


def _legacy_tar(path, target):
    import io
    import tarfile

    with tarfile.open(path, "w") as tar:
        for name in ("sys_info", "pickle", "storages", "tensors"):
            data = pickle.dumps(_Plant(target))
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))


def _torchscript(path, target):
    torch.jit.script(torch.nn.Linear(2, 2)).save(str(path))


def _second_pickle(path, target):
    import zipfile

    torch.save({"epoch": 1}, path)
    with zipfile.ZipFile(path, "a") as archive:
        archive.writestr("archive/extra.pkl", pickle.dumps(_Plant(target)))


@pytest.mark.parametrize(
    "make, message",
    [
        (_legacy_raw, "not torch's zip checkpoint format"),
        (_legacy_torch, "not torch's zip checkpoint format"),
        (_legacy_sys_info, "not torch's zip checkpoint format"),
        (_legacy_tar, "not torch's zip checkpoint format"),
        (_torchscript, "a TorchScript archive"),
        (_second_pickle, "a torch checkpoint holds one pickle, data.pkl"),
    ],
)
def test_no_checkpoint_container_runs_code(tmp_path, official_names, make, message):
    folder, _ = run_folder(tmp_path, official_names)
    target = tmp_path / "planted"
    make(folder / "checkpoints" / "model_latest.pth", target)
    assert not target.exists()
    with pytest.raises(CheckpointError, match=f"refused: {message}"):
        official.load_run_folder(folder, folder / "dinov2.pth", dinov2_cfg=SMALL)
    assert not target.exists(), "a payload ran while the checkpoint was read"
