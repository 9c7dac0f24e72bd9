"""Train the embedded DINO-WM on collected data: encoder first (self-supervised, then frozen), predictor on top.

    python -m pytest_wmrobust.models.dinowm.train encoder   --data data/scene-drawer --run runs/dinowm-scene-drawer
    python -m pytest_wmrobust.models.dinowm.train predictor --data data/scene-drawer --run runs/dinowm-scene-drawer
    python -m pytest_wmrobust.models.dinowm.train export    --data data/scene-drawer --run runs/dinowm-scene-drawer \
        --out models/dinowm/scene-drawer.pt

The encoder is a masked autoencoder over the frames (DINO-WM freezes a
self-supervised DINOv2; this one is pretrained here, then frozen). The predictor
trains teacher-forced on next-frame latents over 3-frame windows, plus an
open-loop loss over the planning horizon (the planner rolls out 5 steps).
Each stage resumes from its saved state; validation loss goes to log.jsonl.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch
import torch.nn.functional as F

from pytest_wmrobust.data import Dataset, Episode
from pytest_wmrobust.precision import PRECISIONS
from pytest_wmrobust.training import (
    RunFolder,
    Windows,
    fit,
    normalisation,
    provenance,
    resolve_precision,
    write_provenance,
)

from ..pixels import to_images
from .architecture import DINOV2_VITS14, DinoWMConfig, MAEDecoder, PatchEncoder, mae_loss
from .checkpoint import save_checkpoint
from .model import DinoWM

if TYPE_CHECKING:
    from .dinov2 import DinoV2Encoder


def train_encoder(
    data: Dataset, run: RunFolder, cfg: DinoWMConfig, steps: int, batch: int, lr: float, precision: str
) -> None:
    train_names, val_names = data.split()
    train = np.concatenate([ep.frames for ep in data.load(train_names)])
    val = to_images(np.concatenate([ep.frames for ep in data.load(val_names)])[::7][:512], cfg.image_size)
    encoder, decoder = PatchEncoder(cfg), MAEDecoder(cfg)
    opt = torch.optim.AdamW([*encoder.parameters(), *decoder.parameters()], lr=lr, weight_decay=0.05)

    def loss_at(step: int) -> torch.Tensor:
        images = to_images(train[np.random.default_rng([1, step]).integers(0, len(train), batch)], cfg.image_size)
        return mae_loss(encoder, decoder, images, 0.5, torch.Generator().manual_seed(step))

    def evaluate() -> dict[str, float]:
        return {"val_loss": float(mae_loss(encoder, decoder, val, 0.5, torch.Generator().manual_seed(0)))}

    fit(
        run,
        "encoder",
        steps,
        {"encoder": encoder, "decoder": decoder},
        opt,
        loss_at,
        evaluate,
        lr=lr,
        warmup=200,
        precision=precision,
        extra={"config": cfg.to_dict()},
        label="encoder (MAE)",
    )


def import_dinov2(run: RunFolder, path: Path, cfg: DinoWMConfig) -> None:
    """DINO-WM's own encoder: a user's DINOv2 ViT-S/14 weights, checked and stored as the run's frozen encoder."""
    from .dinov2 import DinoV2Config, load_dinov2

    encoder = load_dinov2(
        path, DinoV2Config(cfg.image_size, cfg.patch, cfg.encoder_dim, cfg.encoder_depth, cfg.encoder_heads)
    )
    run.save("encoder", {"encoder": encoder.state_dict(), "step": 0, "config": cfg.to_dict(), "source": str(path)})
    run.log("encoder", step=0, train_loss=float("nan"), val_loss=float("nan"))
    print(f"encoder: DINOv2 weights from {path} ({sum(p.numel() for p in encoder.parameters()):,} parameters), frozen")


def _latents(encoder: PatchEncoder | DinoV2Encoder, frames: np.ndarray, chunk: int = 1024) -> torch.Tensor:
    with torch.no_grad():
        return torch.cat(
            [encoder(to_images(frames[i : i + chunk], encoder.cfg.image_size)) for i in range(0, len(frames), chunk)]
        )


class _Cached:
    """Episodes with their frozen-encoder latents precomputed, sampled as windows of K frames."""

    def __init__(
        self, episodes: list[Episode], encoder: PatchEncoder | DinoV2Encoder, norms: dict, k: int, frameskip: int
    ) -> None:
        self.windows = Windows(episodes, k, frameskip)
        self.latents = [_latents(encoder, ep.frames) for ep in episodes]
        self.norms = {key: torch.as_tensor(v, dtype=torch.float32) for key, v in norms.items()}

    def batch(self, rng: np.random.Generator, size: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """A random batch of windows: frozen-encoder tokens, normalised proprio and action blocks."""
        picks, _, raw_proprio, raw_actions = self.windows.batch(rng, size)
        fs, k = self.windows.frameskip, self.windows.frames_per_window
        tokens = torch.stack([self.latents[e][i + fs * np.arange(k)] for e, i in picks])
        proprio = (torch.from_numpy(raw_proprio) - self.norms["proprio_mean"]) / self.norms["proprio_std"]
        actions = (torch.from_numpy(raw_actions) - self.norms["action_mean"]) / self.norms["action_std"]
        return tokens, proprio, actions


def predictor_loss(
    model: DinoWM, tokens: torch.Tensor, proprio: torch.Tensor, actions: torch.Tensor, rollout: int
) -> torch.Tensor:
    """Teacher-forced next-frame loss over the first history+1 frames, plus ``rollout`` open-loop steps."""
    h = model.cfg.history
    pred_t, pred_p = model.predictor(tokens[:, :h], proprio[:, :h], actions[:, :h])
    loss = F.mse_loss(pred_t, tokens[:, 1 : h + 1]) + model.cfg.alpha * F.mse_loss(pred_p, proprio[:, 1 : h + 1])
    if rollout:
        context = torch.cat([tokens[:, :h].flatten(2), proprio[:, :h]], -1)
        predicted = model.unroll(context, actions[:, : h - 1], actions[:, h - 1 : h - 1 + rollout])
        target = torch.cat([tokens[:, h : h + rollout].flatten(2), proprio[:, h : h + rollout]], -1)
        loss = loss + model.distance(predicted, target).mean()
    return loss


def train_predictor(
    data: Dataset, run: RunFolder, cfg: DinoWMConfig, steps: int, batch: int, lr: float, rollout: int, precision: str
) -> None:
    enc_state = run.load("encoder")
    if enc_state is None:
        raise SystemExit(f"{run.root}: train the encoder first (no encoder.pt)")
    model = DinoWM(cfg)
    model.encoder.load_state_dict(enc_state["encoder"])
    model.encoder.requires_grad_(False).eval()
    train_names, val_names = data.split()
    train_eps, val_eps = data.load(train_names), data.load(val_names)
    norms = normalisation(train_eps, cfg.frameskip)
    k = cfg.history + max(1, rollout)
    train, val = (
        _Cached(train_eps, model.encoder, norms, k, cfg.frameskip),
        _Cached(val_eps, model.encoder, norms, k, cfg.frameskip),
    )
    val_batch = val.batch(np.random.default_rng(0), 512)
    opt = torch.optim.AdamW(model.predictor.parameters(), lr=lr, weight_decay=0.01)
    h = cfg.history

    def evaluate() -> dict[str, float]:
        tok, pro, _ = val_batch
        copy = F.mse_loss(tok[:, h - 1], tok[:, h]) + cfg.alpha * F.mse_loss(pro[:, h - 1], pro[:, h])
        return {"val_loss": float(predictor_loss(model, *val_batch, rollout)), "copy_last_baseline": float(copy)}

    fit(
        run,
        "predictor",
        steps,
        {"predictor": model.predictor},
        opt,
        lambda step: predictor_loss(model, *train.batch(np.random.default_rng([2, step]), batch), rollout),
        evaluate,
        lr=lr,
        warmup=300,
        precision=precision,
        clip=1.0,
        extra={"rollout": rollout, "norms": {key: torch.as_tensor(v) for key, v in norms.items()}},
    )


def export(
    data: Dataset, run: RunFolder, cfg: DinoWMConfig, out: Path, argv: list[str], evaluation: Path | None
) -> None:
    enc, pred = run.load("encoder"), run.load("predictor")
    if enc is None or pred is None:
        raise SystemExit(f"{run.root}: train both stages before export")
    model = DinoWM(cfg, {k: v.numpy() for k, v in pred["norms"].items()})
    model.encoder.load_state_dict(enc["encoder"])
    model.predictor.load_state_dict(pred["predictor"])
    record = provenance(
        data,
        [
            f"python -m pytest_wmrobust.models.dinowm.train encoder --data {data.root} --run {run.root} "
            f"--steps {enc['step']} --image-size {cfg.image_size} --patch {cfg.patch} "
            f"--precision {enc.get('precision', 'fp32')}",
            f"python -m pytest_wmrobust.models.dinowm.train predictor --data {data.root} --run {run.root} "
            f"--steps {pred['step']} --rollout {pred.get('rollout', 3)} --precision {pred.get('precision', 'fp32')}",
            "python -m pytest_wmrobust.models.dinowm.train " + " ".join(argv),
        ],
        evaluation,
        encoder_steps=enc["step"],
        predictor_steps=pred["step"],
        encoder_val_loss=run.history("encoder")[-1]["val_loss"],
        predictor_val_loss=run.history("predictor")[-1]["val_loss"],
        predictor_copy_last_baseline=run.history("predictor")[-1]["copy_last_baseline"],
        training={
            stage: {k: s.get(k) for k in ("precision", "parts", "seconds")}
            for stage, s in (("encoder", enc), ("predictor", pred))
        },
    )
    save_checkpoint(model, out, record)
    write_provenance(out, record)
    print(json.dumps(record, indent=1))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m pytest_wmrobust.models.dinowm.train", description=__doc__.splitlines()[0]
    )
    parser.add_argument("stage", choices=("encoder", "predictor", "export"))
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--run", type=Path, required=True)
    parser.add_argument("--steps", type=int, default=None, help="encoder default 4000, predictor default 12000")
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--lr", type=float, default=None)
    parser.add_argument(
        "--rollout", type=int, default=3, help="open-loop steps in the predictor loss (0 = teacher forcing only)"
    )
    parser.add_argument("--out", type=Path, help="export: checkpoint file to write")
    parser.add_argument("--eval", type=Path, default=None, help="export: clean-success JSON from closed_loop --out")
    parser.add_argument(
        "--dinov2",
        type=Path,
        default=None,
        help="encoder: use this DINOv2 ViT-S/14 state dict (torch hub key names) instead of training one",
    )
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument(
        "--precision",
        default="auto",
        choices=PRECISIONS,
        help="auto (bf16 autocast where the CPU has AMX, else fp32), fp32 or bf16",
    )
    parser.add_argument("--image-size", type=int, default=None, help="encoder: input size (default: the data's)")
    parser.add_argument("--patch", type=int, default=None, help="encoder: patch size (default: a quarter of the input)")
    args = parser.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    precision = resolve_precision(args.precision)
    data, run = Dataset(args.data), RunFolder(args.run)
    proprio_dim = int(data.load(data.names[:1])[0].proprio.shape[1])
    if args.stage == "encoder":
        if args.dinov2 is not None:
            import_dinov2(run, args.dinov2, DinoWMConfig(**DINOV2_VITS14, proprio_dim=proprio_dim))
        else:
            size = args.image_size or int(data.manifest["image_size"])
            cfg = DinoWMConfig(image_size=size, patch=args.patch or size // 4, proprio_dim=proprio_dim)
            train_encoder(data, run, cfg, args.steps or 4000, args.batch, args.lr or 1e-3, precision)
        return
    encoder_state = run.load("encoder")
    if encoder_state is None:
        raise SystemExit(f"{run.root}: train (or import with --dinov2) the encoder first (no encoder.pt)")
    cfg = DinoWMConfig(**encoder_state["config"])  # the encoder fixes the shapes the predictor is built for
    if args.stage == "predictor":
        train_predictor(data, run, cfg, args.steps or 12000, args.batch, args.lr or 5e-4, args.rollout, precision)
    else:
        if args.out is None:
            parser.error("export needs --out")
        export(data, run, cfg, args.out, argv if argv is not None else __import__("sys").argv[1:], args.eval)


if __name__ == "__main__":
    main()
