"""Build the DINO-WM and DINOv2 test fixtures with the upstream code itself and record upstream's outputs.

Run it in a venv of its own that has what the upstream code imports (torch, torchvision, hydra-core,
omegaconf, accelerate, einops, wandb, tqdm, psutil, pillow), never in this project's venv:

    python tests/upstream/generate_dinowm.py --dino-wm PATH/dino_wm --dinov2 PATH/dinov2 --out tests/upstream/dinowm

What it does, all with the checkouts' own code (nothing of theirs is copied here):

1. builds a tiny DINOv2 with ``dinov2.hub.backbones._make_dinov2_model`` (the hub's builder, the hub's
   defaults: interpolate_offset 0.1, no antialias, LayerScale 1.0, MemEffAttention blocks) at random init and
   writes its ``state_dict()`` as the hub's ``*_pretrain.pth`` files hold it (``dinov2_tiny.pth``);
2. trains DINO-WM for one epoch by running its ``train.py`` (hydra CLI, accelerate, its Trainer and
   ``save_ckpt``) on a small synthetic trajectory dataset, the tiny DINOv2 standing in for the hub download
   (``torch.hub.load`` returns it); the run folder keeps ``hydra.yaml`` and ``checkpoints/model_latest.pth``
   exactly as train.py wrote them, and ``wmrobust-norms.json`` holds the dataset's statistics in
   DINO-WM's own shape (per env-action dimension, per proprio dimension);
3. loads the run back the way DINO-WM's ``plan.py`` does (``torch.load`` of the pickled modules,
   ``VWorldModel`` from ``hydra.yaml``) and records, for fixed inputs, DINOv2 patch tokens, the upstream
   preprocessing (``Preprocessor.transform_obs`` with the dataset's transform, then ``encoder_transform``),
   ``encode_obs``, one-step and five-step ``VWorldModel.rollout`` and ``create_objective_fn`` costs
   (``reference.npz``; ``meta.json`` says what each array is and which commits made them).

The one deviation: DINO-WM's ``Attention.__init__`` puts its mask on ``'cuda'``; without a GPU the
generator keeps that tensor on the CPU (a device move only; no arithmetic changes).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ENV_ACTION_DIM, PROPRIO_DIM, CAMERA = 5, 6, 96
STORED = 2  # candidates whose whole rollouts are kept (costs are kept for all 8)
TINY_DINOV2 = {"img_size": 224, "patch_size": 14, "embed_dim": 64, "depth": 1, "num_heads": 1, "mlp_ratio": 1.0}
TRAIN_OVERRIDES = [
    "env=wmrobust_synthetic",
    "img_size=64",
    "frameskip=5",
    "num_hist=3",
    "has_decoder=false",
    "model.train_decoder=false",
    "predictor.depth=2",
    "predictor.heads=2",
    "predictor.mlp_dim=16",
    "+predictor.dim_head=8",
    "training.epochs=1",
    "training.batch_size=4",
    "training.seed=0",
]
ENV_YAML = """name: wmrobust_synthetic
args: []
kwargs: {}
dataset:
  _target_: generate_dinowm.synthetic_dataset
  data_path: synthetic
  transform:
    _target_: datasets.img_transforms.default_transform
    img_size: ${img_size}
decoder_path: null
num_workers: 0
"""


def render(proprio, size: int = CAMERA):
    """A smooth synthetic camera frame (uint8 HxWx3) of a proprioceptive state: a gradient and two squares."""
    import numpy as np

    yy, xx = np.mgrid[0:size, 0:size] / size
    img = np.stack([0.3 + 0.4 * yy, 0.2 + 0.3 * xx, 0.5 - 0.3 * yy * xx], -1)
    x, y, z, c, s, grip = proprio
    for (cx, cy), colour, half in (
        ((0.5 + 0.35 * x, 0.5 + 0.35 * y), (0.9, 0.2 + 0.6 * grip, 0.1), 0.08 + 0.03 * z),
        ((0.5 + 0.2 * c, 0.5 + 0.2 * s), (0.1, 0.3, 0.9), 0.06),
    ):
        inside = (np.abs(xx - cx) < half) & (np.abs(yy - cy) < half)
        img[inside] = colour
    return (np.clip(img, 0, 1) * 255).round().astype(np.uint8)


def trajectories(n: int, length: int, seed: int):
    """Random 5-D env actions in [-1, 1] and the 6-D proprioception they drive (x, y, z, cos, sin, gripper)."""
    import numpy as np

    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (n, length, ENV_ACTION_DIM)).astype(np.float32)
    proprio = np.zeros((n, length, PROPRIO_DIM), np.float32)
    pos, yaw, grip = rng.uniform(-0.5, 0.5, (n, 3)), rng.uniform(-3, 3, n), rng.uniform(0, 1, n)
    for t in range(length):
        proprio[:, t] = np.column_stack([pos, np.cos(yaw), np.sin(yaw), grip])
        pos = np.clip(pos + 0.05 * actions[:, t, :3], -1, 1)
        yaw, grip = yaw + 0.1 * actions[:, t, 3], np.clip(grip + 0.1 * actions[:, t, 4], 0, 1)
    return actions, proprio


def synthetic_dataset(
    transform,
    data_path: str = "synthetic",
    num_hist: int = 3,
    num_pred: int = 1,
    frameskip: int = 5,
    n_traj: int = 6,
    length: int = 50,
    seed: int = 0,
):
    """DINO-WM's dataset interface (``load_*_slice_train_val``) on synthetic trajectories, split and sliced by it."""
    import numpy as np
    import torch
    from datasets.traj_dset import TrajDataset, get_train_val_sliced
    from einops import rearrange

    actions, proprio = trajectories(n_traj, length, seed)
    frames = np.stack([[render(p) for p in traj] for traj in proprio])

    class SyntheticDataset(TrajDataset):
        def __init__(self):
            self.transform = transform
            self.actions, self.proprios = torch.from_numpy(actions), torch.from_numpy(proprio)
            self.states = self.proprios.clone()
            self.action_dim, self.proprio_dim, self.state_dim = ENV_ACTION_DIM, PROPRIO_DIM, PROPRIO_DIM
            self.action_mean, self.action_std = self.actions.mean((0, 1)), self.actions.std((0, 1))
            self.proprio_mean, self.proprio_std = self.proprios.mean((0, 1)), self.proprios.std((0, 1))
            self.state_mean, self.state_std = self.proprio_mean, self.proprio_std
            self.actions = (self.actions - self.action_mean) / self.action_std
            self.proprios = (self.proprios - self.proprio_mean) / self.proprio_std

        def get_seq_length(self, idx):
            return length

        def __len__(self):
            return n_traj

        def __getitem__(self, idx):
            image = rearrange(torch.from_numpy(frames[idx]), "T H W C -> T C H W") / 255.0
            obs = {"visual": self.transform(image), "proprio": self.proprios[idx]}
            return obs, self.actions[idx], self.states[idx], {}

    dset = SyntheticDataset()
    train, val, train_slices, val_slices = get_train_val_sliced(dset, 0.9, 42, num_hist + num_pred, frameskip)
    return {"train": train_slices, "valid": val_slices}, {"train": train, "valid": val}


def tiny_dinov2(dinov2: Path, weights: Path | None = None):
    """The tiny DINOv2, built by the hub's own builder; ``weights`` loaded strictly as the hub loads its files."""
    import torch

    sys.path.insert(0, str(dinov2))
    from functools import partial

    from dinov2.hub.backbones import _make_dinov2_model
    from dinov2.layers import MemEffAttention, NestedTensorBlock

    model = _make_dinov2_model(
        arch_name="DinoVisionTransformer",
        pretrained=False,
        block_fn=partial(NestedTensorBlock, attn_class=MemEffAttention),
        **TINY_DINOV2,
    )
    if weights is not None:
        model.load_state_dict(torch.load(weights, map_location="cpu"), strict=True)
    return model


def patch_upstream(dinov2: Path, weights: Path) -> None:
    """``torch.hub.load('facebookresearch/dinov2', ...)`` gives the tiny DINOv2; on a CPU-only machine, 'cpu'."""
    import torch

    real_load = torch.hub.load
    torch.hub.load = lambda repo, model, *a, **k: (
        tiny_dinov2(dinov2, weights) if repo == "facebookresearch/dinov2" else real_load(repo, model, *a, **k)
    )
    if not torch.cuda.is_available():
        real_to = torch.Tensor.to

        def to(self, *args, **kwargs):
            if args and isinstance(args[0], str) and args[0].startswith("cuda"):
                args = ("cpu", *args[1:])
            return real_to(self, *args, **kwargs)

        torch.Tensor.to = to


def train_upstream(dino_wm: Path, dinov2: Path, weights: Path, conf: Path, run_dir: Path) -> None:
    """Run DINO-WM's ``train.py`` through its hydra entry point (in this process, after :func:`patch_upstream`)."""
    import runpy

    patch_upstream(dinov2, weights)
    sys.path.insert(0, str(dino_wm))
    sys.argv = [
        str(dino_wm / "train.py"),
        *TRAIN_OVERRIDES,
        f"hydra.searchpath=[file://{conf}]",
        f"hydra.run.dir={run_dir}",
    ]
    runpy.run_path(str(dino_wm / "train.py"), run_name="__main__")


def load_like_plan(dino_wm: Path, run: Path):
    """The world model as DINO-WM's ``plan.py`` builds it: pickled modules from the checkpoint, the rest hydra.yaml."""
    import hydra
    import torch
    from omegaconf import OmegaConf

    cfg = OmegaConf.load(run / "hydra.yaml")
    payload = torch.load(run / "checkpoints" / "model_latest.pth", map_location="cpu", weights_only=False)
    parts = {k: payload[k] for k in ("predictor", "proprio_encoder", "action_encoder") if k in payload}
    model = hydra.utils.instantiate(
        cfg.model,
        encoder=hydra.utils.instantiate(cfg.encoder),
        decoder=None,
        proprio_dim=cfg.proprio_emb_dim,
        action_dim=cfg.action_emb_dim,
        concat_dim=cfg.concat_dim,
        num_action_repeat=cfg.num_action_repeat,
        num_proprio_repeat=cfg.num_proprio_repeat,
        **parts,
    )
    model.to("cpu").eval()  # VWorldModel.eval returns None
    return model, cfg, payload


def references(dino_wm: Path, dinov2: Path, weights: Path, run: Path, out: Path) -> dict:
    """Upstream's outputs for fixed inputs, written to ``out/reference.npz``; returns what ``meta.json`` records."""
    import numpy as np
    import torch
    from einops import rearrange, repeat

    patch_upstream(dinov2, weights)
    sys.path.insert(0, str(dino_wm))
    from datasets.img_transforms import default_transform
    from planning.objectives import create_objective_fn
    from preprocessor import Preprocessor

    wm, cfg, payload = load_like_plan(dino_wm, run)
    datasets, _ = synthetic_dataset(
        default_transform(cfg.img_size), "synthetic", cfg.num_hist, cfg.num_pred, cfg.frameskip
    )
    dset = datasets["train"].dataset.dataset  # TrajSlicerDataset -> TrajSubset -> the dataset with the statistics
    pre = Preprocessor(
        action_mean=dset.action_mean,
        action_std=dset.action_std,
        state_mean=dset.state_mean,
        state_std=dset.state_std,
        proprio_mean=dset.proprio_mean,
        proprio_std=dset.proprio_std,
        transform=dset.transform,
    )
    norms = {k: getattr(dset, k).tolist() for k in ("action_mean", "action_std", "proprio_mean", "proprio_std")}
    (run / "wmrobust-norms.json").write_text(json.dumps(norms, indent=1) + "\n")

    _, proprio = trajectories(1, 4, seed=123)
    frames = np.stack([render(p) for p in proprio[0]])[None]  # (1, 4, 96, 96, 3): 3 context frames, then the goal
    image = render(proprio[0, 0], size=98)  # DINOv2 input: 7 x 7 patches, and its 56 px crop (4 x 4)
    gen = torch.Generator().manual_seed(7)
    actions = torch.randn(8, cfg.num_hist + 4, 25, generator=gen)  # normalised blocks: 2 past, then 5 planned
    actions[:, : cfg.num_hist - 1] = actions[0, : cfg.num_hist - 1]  # as in planning: one past, 8 candidate futures
    out_arrays: dict[str, np.ndarray] = {
        "frames": frames,
        "proprio": proprio,
        "image": image,
        "actions": actions.numpy(),
    }
    with torch.no_grad():
        x = (torch.from_numpy(image).permute(2, 0, 1)[None] / 255.0 - 0.5) / 0.5
        for px in (98, 56):
            tokens = wm.encoder.base_model.forward_features(x[..., :px, :px])["x_norm_patchtokens"]
            out_arrays[f"dinov2_tokens_{px}"] = tokens.numpy()
        # the dataset's path (``__getitem__``: /255, T C H W, its transform): Preprocessor.transform_obs would do the
        # same, but its Resize takes no 5-D batch unless the frames already are img_size (then it returns them as is)
        visual = dset.transform(rearrange(torch.from_numpy(frames[0]), "T H W C -> T C H W") / 255.0)[None]
        obs = {"visual": visual, "proprio": pre.normalize_proprios(torch.from_numpy(proprio))}
        out_arrays["encoder_input_0"] = wm.encoder_transform(obs["visual"][0, :1]).numpy()
        z_obs = wm.encode_obs(obs)
        out_arrays["encode_visual"], out_arrays["encode_proprio"] = z_obs["visual"].numpy(), z_obs["proprio"].numpy()
        n, b = cfg.num_hist, actions.shape[0]
        obs_0 = {k: repeat(v[:, :n], "1 ... -> b ...", b=b) for k, v in obs.items()}
        z_goal = {k: repeat(v[:, n:], "1 ... -> b ...", b=b) for k, v in z_obs.items()}
        keep = -(wm.action_dim)  # drop the action embedding: visual + each patch's own proprio embedding
        for steps in (1, 5):
            z_obses, z = wm.rollout(obs_0=obs_0, act=actions[:, : n - 1 + steps])
            out_arrays[f"rollout_{steps}"] = z[:STORED, n:, :, :keep].numpy()
            if steps == 5:
                for alpha in (1.0, 0.1):
                    objective = create_objective_fn(alpha=alpha, base=2, mode="last")
                    out_arrays[f"objective_alpha{alpha:g}"] = objective(z_obses, z_goal).numpy()
    np.savez_compressed(out / "reference.npz", **out_arrays)
    return {
        "epoch": payload["epoch"],
        "checkpoint_keys": sorted(payload),
        "img_size": cfg.img_size,
        "encoder_image_size": wm.encoder_image_size,
        "num_hist": cfg.num_hist,
        "frameskip": cfg.frameskip,
        "norms": norms,
    }


def pos37(dinov2: Path, out: Path) -> None:
    """Upstream ``interpolate_pos_encoding`` of a hub-size (37 x 37) grid at 4, 7, 14 (DINO-WM's 196 px) and 16."""
    import numpy as np
    import torch

    sys.path.insert(0, str(dinov2))
    from dinov2.hub.backbones import _make_dinov2_model

    torch.manual_seed(1)
    vit = _make_dinov2_model(arch_name="DinoVisionTransformer", pretrained=False, embed_dim=4, depth=0, num_heads=1)
    with torch.no_grad():
        vit.pos_embed.normal_()
        arrays = {"pos_embed": vit.pos_embed.numpy().copy()}
        for side in (4, 7, 14, 16):
            tokens = torch.zeros(1, 1 + side * side, 4)
            arrays[f"side_{side}"] = vit.interpolate_pos_encoding(tokens, side * 14, side * 14).numpy()
    np.savez_compressed(out / "pos37.npz", **arrays)


def commit(path: Path) -> str:
    """The checked-out commit of an upstream repository (``CalledProcessError`` if it is not a git checkout)."""
    return subprocess.run(
        ["git", "-C", str(path), "rev-parse", "HEAD"], check=True, capture_output=True, text=True
    ).stdout.strip()


def versions() -> dict:
    """Versions of what the upstream code ran on."""
    import importlib.metadata as md

    return {
        p: md.version(p) for p in ("torch", "torchvision", "accelerate", "hydra-core", "omegaconf", "einops", "numpy")
    }


def main() -> None:
    """Generate every fixture into ``--out``: the run folder, the DINOv2 weights, references and metadata."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dino-wm", type=Path, required=True, help="a checkout of github.com/gaoyuezhou/dino_wm")
    ap.add_argument("--dinov2", type=Path, required=True, help="a checkout of github.com/facebookresearch/dinov2")
    ap.add_argument("--out", type=Path, required=True, help="folder to write the fixtures into (replaced)")
    ap.add_argument("--stage", choices=("all", "train", "references"), default="all", help=argparse.SUPPRESS)
    ap.add_argument("--work", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    dino_wm, dinov2, out = args.dino_wm.resolve(), args.dinov2.resolve(), args.out.resolve()
    if args.stage == "train":
        return train_upstream(dino_wm, dinov2, out / "dinov2_tiny.pth", args.work / "conf", args.work / "run")
    if args.stage == "references":
        meta = references(dino_wm, dinov2, out / "dinov2_tiny.pth", out / "run", out)
        return print(json.dumps(meta))

    import torch

    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    torch.manual_seed(0)
    torch.save(tiny_dinov2(dinov2).state_dict(), out / "dinov2_tiny.pth")
    pos37(dinov2, out)
    env = {
        **os.environ,
        "WANDB_MODE": "disabled",
        "WANDB_SILENT": "true",
        "HYDRA_FULL_ERROR": "1",
        "PYTHONPATH": os.pathsep.join([str(Path(__file__).parent), str(dino_wm)]),
    }
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        (work / "conf" / "env").mkdir(parents=True)
        (work / "conf" / "env" / "wmrobust_synthetic.yaml").write_text(ENV_YAML)
        base = [
            sys.executable,
            __file__,
            "--dino-wm",
            str(dino_wm),
            "--dinov2",
            str(dinov2),
            "--out",
            str(out),
            "--work",
            str(work),
        ]
        subprocess.run([*base, "--stage", "train"], check=True, env=env, cwd=work)
        (out / "run" / "checkpoints").mkdir(parents=True)
        shutil.copy(work / "run" / "hydra.yaml", out / "run" / "hydra.yaml")
        shutil.copy(work / "run" / "checkpoints" / "model_latest.pth", out / "run" / "checkpoints" / "model_latest.pth")
        dropped = sorted(
            str(p.relative_to(work / "run"))
            for p in (work / "run").rglob("*")
            if p.is_file() and p.name not in ("hydra.yaml", "model_latest.pth")
        )
    done = subprocess.run([*base[:-2], "--stage", "references"], check=True, env=env, stdout=subprocess.PIPE, text=True)
    meta = json.loads(done.stdout.strip().splitlines()[-1])
    meta.update(
        upstream={
            "dino_wm": {"url": "https://github.com/gaoyuezhou/dino_wm", "commit": commit(dino_wm)},
            "dinov2": {"url": "https://github.com/facebookresearch/dinov2", "commit": commit(dinov2)},
        },
        versions=versions(),
        cuda=torch.cuda.is_available(),
        train_overrides=TRAIN_OVERRIDES,
        tiny_dinov2=TINY_DINOV2,
        dropped_from_run_folder=dropped,
        arrays={
            "frames": "uint8 (1, 4, 96, 96, 3): camera frames, 3 context then the goal",
            "proprio": "float32 (1, 4, 6): raw proprioception with each frame",
            "image": "uint8 (98, 98, 3): DINOv2 input; dinov2_tokens_N use its top-left N x N crop, "
            "scaled by (x / 255 - 0.5) / 0.5",
            "dinov2_tokens_N": "x_norm_patchtokens of forward_features at N px",
            "encoder_input_0": "frame 0 after Preprocessor.transform_obs and encoder_transform (1, 3, 56, 56)",
            "encode_visual, encode_proprio": "VWorldModel.encode_obs of the 4 frames",
            "actions": "normalised action blocks (8, 7, 25): 2 past blocks (the same for all), then 8 candidates' 5",
            "rollout_S": "VWorldModel.rollout from the 3 context frames with actions[:, :2 + S]: the S "
            "predicted frames' visual + per-patch proprio embedding, first 2 candidates (2, S, patches, 74)",
            "objective_alphaA": "create_objective_fn(alpha=A, mode='last') of the 5-step rollout to frame 4",
            "pos37.npz": "interpolate_pos_encoding of a 37 x 37 grid (embed_dim 4) at sides 4, 7, 14, 16",
        },
    )
    (out / "meta.json").write_text(json.dumps(meta, indent=1) + "\n")
    print(f"wrote {out}: {sorted(str(p.relative_to(out)) for p in out.rglob('*') if p.is_file())}")


if __name__ == "__main__":
    main()
