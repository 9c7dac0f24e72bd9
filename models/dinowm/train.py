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
from pytest_wmrobust.progress import Progress
from pytest_wmrobust.training import Run, Windows, normalisation, provenance, set_lr, warmup_cosine, write_provenance

from ..pixels import to_images
from .architecture import DINOV2_VITS14, DinoWMConfig, MAEDecoder, PatchEncoder, mae_loss
from .checkpoint import save_checkpoint
from .model import DinoWM

if TYPE_CHECKING:
    from .dinov2 import DinoV2Encoder


def train_encoder(data: Dataset, run: Run, cfg: DinoWMConfig, steps: int, batch: int, lr: float) -> None:
    train_names, val_names = data.split()
    train = np.concatenate([ep.frames for ep in data.load(train_names)])
    val = np.concatenate([ep.frames for ep in data.load(val_names)])[::7][:512]
    encoder, decoder = PatchEncoder(cfg), MAEDecoder(cfg)
    params = [*encoder.parameters(), *decoder.parameters()]
    opt = torch.optim.AdamW(params, lr=lr, weight_decay=0.05)
    state = run.load("encoder")
    step = 0
    if state:
        encoder.load_state_dict(state["encoder"])
        decoder.load_state_dict(state["decoder"])
        opt.load_state_dict(state["opt"])
        step = state["step"]
    with Progress(steps, "steps", "encoder (MAE)", done=step) as bar:
        while step < steps:
            rng = np.random.default_rng([1, step])
            images = to_images(train[rng.integers(0, len(train), batch)], cfg.image_size)
            set_lr(opt, warmup_cosine(lr, step, steps, warmup=200))
            encoder.train(), decoder.train()
            loss = mae_loss(encoder, decoder, images, 0.5, torch.Generator().manual_seed(step))
            opt.zero_grad()
            loss.backward()
            opt.step()
            step += 1
            if step % 250 == 0 or step == steps:
                encoder.eval(), decoder.eval()
                with torch.no_grad():
                    v = float(
                        mae_loss(
                            encoder, decoder, to_images(val, cfg.image_size), 0.5, torch.Generator().manual_seed(0)
                        )
                    )
                run.log("encoder", step=step, train_loss=loss.item(), val_loss=v)
                run.save(
                    "encoder",
                    {
                        "encoder": encoder.state_dict(),
                        "decoder": decoder.state_dict(),
                        "opt": opt.state_dict(),
                        "step": step,
                        "config": cfg.to_dict(),
                    },
                )
            bar.update(1, extra=f"loss {loss.item():.4f}")


def import_dinov2(run: Run, path: Path, cfg: DinoWMConfig) -> None:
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
    data: Dataset, run: Run, cfg: DinoWMConfig, steps: int, batch: int, lr: float, rollout: int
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
    state = run.load("predictor")
    step = 0
    if state:
        model.predictor.load_state_dict(state["predictor"])
        opt.load_state_dict(state["opt"])
        step = state["step"]
    with Progress(steps, "steps", "predictor", done=step) as bar:
        while step < steps:
            set_lr(opt, warmup_cosine(lr, step, steps, warmup=300))
            model.predictor.train()
            loss = predictor_loss(model, *train.batch(np.random.default_rng([2, step]), batch), rollout)
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.predictor.parameters(), 1.0)
            opt.step()
            step += 1
            if step % 250 == 0 or step == steps:
                model.predictor.eval()
                with torch.no_grad():
                    v = float(predictor_loss(model, *val_batch, rollout))
                    tok, pro, _ = val_batch
                    h = cfg.history
                    copy = float(
                        F.mse_loss(tok[:, h - 1], tok[:, h]) + cfg.alpha * F.mse_loss(pro[:, h - 1], pro[:, h])
                    )
                run.log("predictor", step=step, train_loss=loss.item(), val_loss=v, copy_last_baseline=copy)
                run.save(
                    "predictor",
                    {
                        "predictor": model.predictor.state_dict(),
                        "opt": opt.state_dict(),
                        "step": step,
                        "rollout": rollout,
                        "norms": {key: torch.as_tensor(v) for key, v in norms.items()},
                    },
                )
            bar.update(1, extra=f"loss {loss.item():.4f}")


def export(data: Dataset, run: Run, cfg: DinoWMConfig, out: Path, argv: list[str], evaluation: Path | None) -> None:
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
            f"--steps {enc['step']}",
            f"python -m pytest_wmrobust.models.dinowm.train predictor --data {data.root} --run {run.root} "
            f"--steps {pred['step']} --rollout {pred.get('rollout', 3)}",
            "python -m pytest_wmrobust.models.dinowm.train " + " ".join(argv),
        ],
        evaluation,
        encoder_steps=enc["step"],
        predictor_steps=pred["step"],
        encoder_val_loss=run.history("encoder")[-1]["val_loss"],
        predictor_val_loss=run.history("predictor")[-1]["val_loss"],
        predictor_copy_last_baseline=run.history("predictor")[-1]["copy_last_baseline"],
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
    args = parser.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    data, run = Dataset(args.data), Run(args.run)
    proprio_dim = int(data.load(data.names[:1])[0].proprio.shape[1])
    if args.stage == "encoder":
        if args.dinov2 is not None:
            import_dinov2(run, args.dinov2, DinoWMConfig(**DINOV2_VITS14, proprio_dim=proprio_dim))
        else:
            train_encoder(
                data, run, DinoWMConfig(proprio_dim=proprio_dim), args.steps or 4000, args.batch, args.lr or 1e-3
            )
        return
    encoder_state = run.load("encoder")
    if encoder_state is None:
        raise SystemExit(f"{run.root}: train (or import with --dinov2) the encoder first (no encoder.pt)")
    cfg = DinoWMConfig(**encoder_state["config"])  # the encoder fixes the shapes the predictor is built for
    if args.stage == "predictor":
        train_predictor(data, run, cfg, args.steps or 12000, args.batch, args.lr or 5e-4, args.rollout)
    else:
        if args.out is None:
            parser.error("export needs --out")
        export(data, run, cfg, args.out, argv if argv is not None else __import__("sys").argv[1:], args.eval)


if __name__ == "__main__":
    main()
