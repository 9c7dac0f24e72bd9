"""Write small stable-worldmodel LeWM folders with stable-worldmodel's own code, and its outputs on fixed inputs.

    python tests/upstream/generate_lewm.py --stable-worldmodel PATH --stable-pretraining PATH --out DIR
    python tests/upstream/generate_lewm.py --stable-worldmodel PATH --stable-pretraining PATH --verify DIR

PATH is a checkout of galilai-group/stable-worldmodel (its commit is recorded) and a folder holding the
``stable_pretraining`` package (an unpacked wheel of stable-pretraining, which builds LeWM's ViT encoder).
Run it in a separate venv with torch, torchvision, transformers, hydra-core, einops, gymnasium, tqdm and
loguru; the ViT's state-dict key names follow the installed transformers (4.x or 5.x), so run it once per
major version (``--name`` keeps the folders apart). Nothing of upstream is copied: its modules are imported
from PATH. Only imports unrelated to the model are stood in for: the package roots of stable-pretraining
(whose ``__init__`` needs lightning, wandb, ...), lightning's ``Callback`` base class (whose hooks are
no-ops) and ``WandbLogger``, and scikit-learn (used by the eval script's dataset scaler, not by the model).

What it writes, under DIR:
* ``<name>-weights/``: ``save_pretrained(model, run_name, config=cfg.model)`` as in stable-worldmodel's
  docs: ``weights.pt`` + ``config.json``.
* ``<name>-epoch/``: the training script's ``SaveCkptCallback`` at the end of epoch 1 of 1:
  ``weights_epoch_1.pt`` + ``config.json`` (a second architecture variant: predictor width != embedding).
* ``<name>-weights.npz`` / ``<name>-epoch.npz``: upstream's outputs on the inputs recorded in
  ``<name>.json`` (embeddings of frames through the eval script's ``img_transform``, the predictor on a
  3-frame context, ``LeWM.rollout`` over 5 candidate blocks, ``ShootingCostEvaluator(model, GoalMSE())``
  costs), and the metadata: commits, versions, the config overrides, the frames' recipe and sha256.

``--verify DIR`` writes nothing: it reads each folder of DIR written under the installed transformers major
version with upstream's own ``load_pretrained`` and recomputes the outputs, which must agree with the
``.npz`` to 1e-5 (exit status 1 otherwise).
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import importlib.util
import json
import os
import subprocess
import sys
import types
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # imported at run time from the upstream venv only
    import torch
    from omegaconf import DictConfig

FRAMES = {
    "embed224": (11, 3, 224),
    "embed256": (12, 2, 256),
    "embed160": (13, 2, 160),
    "context": (21, 3, 224),
    "goal": (22, 1, 224),
}  # name: (seed, count, size)
BLOCK = 8  # frames are random colour blocks of BLOCK x BLOCK pixels: structure a ViT sees, exact in integers
VARIANTS = {
    "weights": {"embed_dim": 8},
    "epoch": {"embed_dim": 8, "model.predictor.hidden_dim": 12},
}
TINY = {  # overrides of scripts/train/config/lewm.yaml: the shapes upstream trains, at CPU size
    "img_size": 224,
    "patch_size": 14,
    "encoder_scale": "tiny",
    "wm.history_size": 3,
    "model.encoder.hidden_size": "${embed_dim}",
    "model.encoder.num_hidden_layers": 2,
    "model.encoder.num_attention_heads": 2,
    "model.encoder.intermediate_size": 32,
    "model.predictor.depth": 2,
    "model.predictor.heads": 2,
    "model.predictor.dim_head": 8,
    "model.predictor.mlp_dim": 32,
    "model.projector.hidden_dim": 32,
    "model.pred_proj.hidden_dim": 32,
    "model.action_encoder.input_dim": 25,  # the training script sets frameskip (5) x env action dim (5)
}
CANDIDATES, HORIZON, ACTION_DIM = 4, 5, 25


def frames(seed: int, count: int, size: int) -> np.ndarray:
    """uint8 (count, size, size, 3): random colour blocks (the recipe the tests regenerate and check by sha256)."""
    small = np.random.default_rng(seed).integers(0, 256, (count, size // BLOCK, size // BLOCK, 3), dtype=np.uint8)
    return np.ascontiguousarray(small.repeat(BLOCK, 1).repeat(BLOCK, 2))


def module_from_file(name: str, path: Path) -> types.ModuleType:
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def stand_ins(spt_root: Path) -> None:
    """Package shells and no-op stand-ins for the imports that have nothing to do with the model."""
    for name in ("stable_pretraining", "stable_pretraining.backbone", "stable_pretraining.data"):
        shell = types.ModuleType(name)
        shell.__path__ = [str(spt_root / Path(*name.split(".")))]
        sys.modules[name] = shell
    for name in ("backbone.utils", "data.dataset_stats"):
        module = importlib.import_module(f"stable_pretraining.{name}")
        parent, _, leaf = f"stable_pretraining.{name}".rpartition(".")
        setattr(sys.modules[parent], leaf, module)
    sys.modules["stable_pretraining"].backbone = sys.modules["stable_pretraining.backbone"]
    sys.modules["stable_pretraining"].data = sys.modules["stable_pretraining.data"]

    class Callback:  # lightning.pytorch.callbacks.Callback: every hook is a no-op there too
        def on_train_epoch_end(self, trainer: object, pl_module: object) -> None:
            return None

    lightning = {
        "lightning": {},
        "lightning.pytorch": {},
        "lightning.pytorch.callbacks": {"Callback": Callback},
        "lightning.pytorch.loggers": {"WandbLogger": object},
    }
    for name, attrs in lightning.items():
        sys.modules.setdefault(name, types.ModuleType(name)).__dict__.update(attrs)
    if importlib.util.find_spec("sklearn") is None:
        sklearn = types.ModuleType("sklearn")
        sklearn.preprocessing = types.ModuleType("sklearn.preprocessing")
        sys.modules.update({"sklearn": sklearn, "sklearn.preprocessing": sklearn.preprocessing})


def git_commit(path: Path) -> tuple[str, list[str]]:
    """The checkout's commit and any modified source files in it (a dirty tree is recorded, not hidden)."""
    head = subprocess.run(["git", "-C", str(path), "rev-parse", "HEAD"], capture_output=True, text=True, check=True)
    status = subprocess.run(
        ["git", "-C", str(path), "status", "--porcelain", "--", "*.py", "*.yaml"],
        capture_output=True,
        text=True,
        check=True,
    )
    return head.stdout.strip(), [line for line in status.stdout.splitlines() if line.strip()]


def model_config(swm: Path, overrides: dict) -> DictConfig:
    """``cfg.model`` of the training config with the tiny overrides, resolved as the training script sees it."""
    from omegaconf import OmegaConf

    cfg = OmegaConf.load(swm / "scripts" / "train" / "config" / "lewm.yaml")
    for key, value in {**TINY, **overrides}.items():
        OmegaConf.update(cfg, key, value, force_add=True)
    return cfg


def perturb(model: torch.nn.Module, seed: int) -> None:
    """Move every weight off its initial value (AdaLN-zero gates included) and give BatchNorm running statistics."""
    import torch

    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in model.parameters():
            p.add_(torch.randn(p.shape, generator=gen) * 0.1)
        for m in model.modules():
            if isinstance(m, torch.nn.BatchNorm1d):
                m.running_mean.copy_(torch.randn(m.running_mean.shape, generator=gen) * 0.1)
                m.running_var.copy_(1.0 + torch.rand(m.running_var.shape, generator=gen))
                m.num_batches_tracked.fill_(10)


def references(model: torch.nn.Module, eval_wm: types.ModuleType, img_size: int, seed: int) -> dict[str, np.ndarray]:
    """Upstream's own outputs on the recorded inputs."""
    from types import SimpleNamespace

    import torch
    from stable_worldmodel.planning import GoalMSE, ShootingCostEvaluator

    transform = eval_wm.img_transform(SimpleNamespace(eval=SimpleNamespace(img_size=img_size)))

    def pixels(name: str) -> torch.Tensor:
        return torch.stack([transform(f).as_subclass(torch.Tensor) for f in frames(*FRAMES[name])])[
            None
        ]  # (1, T, 3, s, s)

    out: dict[str, np.ndarray] = {}
    with torch.no_grad():
        for name in ("embed224", "embed256", "embed160"):
            out[name] = model.encode({"pixels": pixels(name)})["emb"][0].numpy()
        gen = torch.Generator().manual_seed(seed + 1)
        history = torch.randn(1, 2, ACTION_DIM, generator=gen)
        candidates = torch.randn(1, CANDIDATES, HORIZON, ACTION_DIM, generator=gen)
        context = model.encode({"pixels": pixels("context")})["emb"]
        teacher = torch.cat([history, candidates[:, 0, :1]], 1)
        out["predict"] = model.predict(context, model.action_encoder(teacher))[0].numpy()
        info = {
            "pixels": pixels("context")[:, None].expand(1, CANDIDATES, -1, -1, -1, -1),
            "goal": pixels("goal")[:, None].expand(1, CANDIDATES, -1, -1, -1, -1),
            "action": torch.zeros(1, CANDIDATES, 1, ACTION_DIM),
            "action_history": history[:, None].expand(1, CANDIDATES, -1, -1),
        }
        cost = ShootingCostEvaluator(model, GoalMSE()).get_cost(info, candidates)
        out["rollout"] = info["predicted_emb"][0, :, 3:].numpy()  # (S, 5, D) after the 3 context entries
        out["rollout_context"] = info["predicted_emb"][0, 0, :3].numpy()
        out["goal_emb"] = info["goal_emb"][0].numpy()
        out["cost"] = cost[0].numpy()
        out["action_history"], out["candidates"] = history[0].numpy(), candidates[0].numpy()
    return out


def verify(root: Path, eval_wm: types.ModuleType) -> bool:
    """Whether upstream's ``load_pretrained`` reads every folder of this transformers generation in ``root``
    and reproduces its recorded outputs."""
    import transformers
    from stable_worldmodel.wm.utils import load_pretrained

    ok = True
    for meta_path in sorted(root.glob(f"tf{transformers.__version__.split('.')[0]}-*.json")):
        meta = json.loads(meta_path.read_text())
        model = load_pretrained(str((root / meta_path.stem).resolve())).eval()
        ref = np.load(root / f"{meta_path.stem}.npz")
        out = references(model, eval_wm, meta["model_config"]["encoder"]["image_size"], meta["seed"])
        worst = {k: float(np.abs(out[k] - ref[k]).max()) for k in ref.files}
        ok &= max(worst.values()) <= 1e-5
        print(
            f"{meta_path.stem}: max abs difference {max(worst.values()):.1e} "
            f"({', '.join(f'{k} {v:.1e}' for k, v in worst.items() if k not in ('action_history', 'candidates'))})"
        )
    return ok


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stable-worldmodel", type=Path, required=True, help="a git checkout of stable-worldmodel")
    parser.add_argument(
        "--stable-pretraining",
        type=Path,
        required=True,
        help="a folder holding the stable_pretraining package (e.g. its unpacked wheel)",
    )
    target = parser.add_mutually_exclusive_group(required=True)
    target.add_argument("--out", type=Path, help="folder to write the LeWM folders and references into")
    target.add_argument("--verify", type=Path, help="folder of committed ones to check against upstream instead")
    parser.add_argument("--name", default=None, help="folder prefix (default: tf<transformers major version>)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    swm, spt = args.stable_worldmodel.resolve(), args.stable_pretraining.resolve()
    commit, dirty = git_commit(swm)
    sys.path.insert(0, str(swm))
    stand_ins(spt)

    import hydra
    import torch
    import torchvision
    import transformers
    from omegaconf import OmegaConf
    from stable_worldmodel.wm.utils import save_pretrained

    eval_wm = module_from_file("swm_eval_wm", swm / "scripts" / "plan" / "eval_wm.py")
    if args.verify:
        sys.exit(0 if verify(args.verify, eval_wm) else 1)
    train = module_from_file("swm_train_lewm", swm / "scripts" / "train" / "lewm.py")
    name = args.name or f"tf{transformers.__version__.split('.')[0]}"
    spt_version = next(
        (
            line.split(":", 1)[1].strip()
            for meta in spt.glob("stable_pretraining-*.dist-info/METADATA")
            for line in meta.read_text().splitlines()
            if line.startswith("Version:")
        ),
        "unknown",
    )
    args.out.mkdir(parents=True, exist_ok=True)
    for variant, overrides in VARIANTS.items():
        cfg = model_config(swm, overrides)
        torch.manual_seed(args.seed)
        model = hydra.utils.instantiate(cfg.model)
        perturb(model, args.seed)
        model.eval()
        folder = args.out / f"{name}-{variant}"
        cache = args.out / ".swm-cache"
        if variant == "weights":
            save_pretrained(model, run_name=folder.name, config=cfg.model, cache_dir=str(cache))
        else:  # the training script's callback, at the end of its only epoch (it writes via save_pretrained too)
            os.environ["STABLEWM_HOME"] = str(cache)
            callback = train.SaveCkptCallback(run_name=folder.name, cfg=cfg.model, epoch_interval=1)
            trainer = types.SimpleNamespace(is_global_zero=True, current_epoch=0, max_epochs=1)
            callback.on_train_epoch_end(trainer, types.SimpleNamespace(model=model))
        written = cache / "checkpoints" / folder.name
        folder.mkdir(exist_ok=True)
        for f in written.iterdir():
            f.replace(folder / f.name)
        written.rmdir()
        ref = references(model, eval_wm, cfg.img_size, args.seed)
        np.savez_compressed(args.out / f"{folder.name}.npz", **ref)
        meta = {
            "generator": "tests/upstream/generate_lewm.py",
            "stable_worldmodel_commit": commit,
            "stable_worldmodel_modified_files": dirty,
            "stable_pretraining_version": spt_version,
            "transformers": transformers.__version__,
            "torch": torch.__version__,
            "torchvision": torchvision.__version__,
            "seed": args.seed,
            "saved_by": "save_pretrained" if variant == "weights" else "scripts/train/lewm.py SaveCkptCallback",
            "config_overrides": {**TINY, **overrides},
            "model_config": OmegaConf.to_container(cfg.model, resolve=True),
            "frames": {
                k: {
                    "seed": s,
                    "count": n,
                    "size": z,
                    "block": BLOCK,
                    "sha256": hashlib.sha256(frames(s, n, z).tobytes()).hexdigest(),
                }
                for k, (s, n, z) in FRAMES.items()
            },
            "files": {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())},
            "keys": len(torch.load(next(folder.glob("*.pt")), weights_only=True)),
        }
        (args.out / f"{folder.name}.json").write_text(json.dumps(meta, indent=1) + "\n")
        print(f"{folder}: {meta['files']}, {meta['keys']} keys; cost {ref['cost']}")
    cache = args.out / ".swm-cache"
    for leftover in sorted(cache.rglob("*"), reverse=True):
        leftover.rmdir()
    cache.rmdir()


if __name__ == "__main__":
    main()
