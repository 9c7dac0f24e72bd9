"""Train the embedded LeWM end to end on collected data: encoder, projector and predictor together.

    python -m pytest_wmrobust.models.lewm.train fit    --data data/cube --run runs/lewm-cube
    python -m pytest_wmrobust.models.lewm.train export --data data/cube --run runs/lewm-cube --out models/lewm/cube.pt

Loss, as LeWM's: next-embedding MSE over a 3-frame history (teacher forced) +
``sigreg_weight`` x SIGReg of the batch's embeddings. Added here (as for the
shipped DINO-WM): an open-loop term over ``--rollout`` steps, since the planner
rolls out 5. The state resumes from ``fit.pt``; validation loss goes to log.jsonl.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from pytest_wmrobust.data import Dataset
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

from .architecture import LeWMConfig, sigreg
from .checkpoint import save_checkpoint
from .model import LeWM


def losses(
    model: LeWM, frames: np.ndarray, actions: torch.Tensor, rollout: int, generator: torch.Generator
) -> dict[str, torch.Tensor]:
    """Prediction, open-loop and SIGReg terms for windows of frames (B, K, s, s, 3) and action blocks (B, K-1, A)."""
    h, cfg = model.history, model.cfg
    emb = model.embed(frames)
    pred = model.predictor(emb[:, :h], actions[:, :h])
    out = {
        "prediction": F.mse_loss(pred, emb[:, 1 : h + 1]),
        "sigreg": sigreg(emb.flatten(0, 1), cfg.sigreg_directions, generator),
    }
    if rollout:
        ahead = model.unroll(emb[:, :h], actions[:, : h - 1], actions[:, h - 1 : h - 1 + rollout])
        out["open_loop"] = F.mse_loss(ahead, emb[:, h : h + rollout])
    out["total"] = out["prediction"] + out.get("open_loop", 0.0) + cfg.sigreg_weight * out["sigreg"]
    return out


def train(
    data: Dataset, run: RunFolder, cfg: LeWMConfig, steps: int, batch: int, lr: float, rollout: int, precision: str
) -> None:
    train_names, val_names = data.split()
    train_eps, val_eps = data.load(train_names), data.load(val_names)
    norms = normalisation(train_eps, cfg.frameskip)
    norms = {k: norms[k] for k in LeWM.NORMS}
    k = cfg.history + max(1, rollout)
    windows, val = Windows(train_eps, k, cfg.frameskip), Windows(val_eps, k, cfg.frameskip)
    model = LeWM(cfg, norms)
    mean, std = model.action_mean, model.action_std
    _, val_frames, _, val_blocks = val.batch(np.random.default_rng(0), 256)
    val_actions = (torch.from_numpy(val_blocks) - mean) / std
    opt = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=lr, weight_decay=0.05)

    def loss_at(step: int) -> torch.Tensor:
        _, frames, _, actions = windows.batch(np.random.default_rng([3, step]), batch)
        actions_n = (torch.from_numpy(actions) - mean) / std
        return losses(model, frames, actions_n, rollout, torch.Generator().manual_seed(step))["total"]

    def evaluate() -> dict[str, float]:
        v = losses(model, val_frames, val_actions, rollout, torch.Generator().manual_seed(0))
        emb = model.embed(val_frames)
        copy = float(F.mse_loss(emb[:, cfg.history - 1], emb[:, cfg.history]))
        return {**{f"val_{name}": float(t) for name, t in v.items()}, "copy_last_baseline": copy}

    fit(
        run,
        "fit",
        steps,
        {"model": model},
        opt,
        loss_at,
        evaluate,
        lr=lr,
        warmup=300,
        precision=precision,
        clip=1.0,
        extra={"rollout": rollout, "config": cfg.to_dict()},
        label="lewm (end to end)",
    )


def export(data: Dataset, run: RunFolder, cfg: LeWMConfig, out: Path, argv: list[str], evaluation: Path | None) -> None:
    state = run.load("fit")
    if state is None:
        raise SystemExit(f"{run.root}: nothing trained yet (no fit.pt)")
    model = LeWM(LeWMConfig(**state["config"]))
    model.load_state_dict(state["model"])
    last = run.history("fit")[-1]
    record = provenance(
        data,
        [
            f"python -m pytest_wmrobust.models.lewm.train fit --data {data.root} --run {run.root} "
            f"--steps {state['step']} --rollout {state['rollout']} --image-size {model.cfg.image_size} "
            f"--patch {model.cfg.patch} --precision {state.get('precision', 'fp32')}",
            "python -m pytest_wmrobust.models.lewm.train " + " ".join(argv),
        ],
        evaluation,
        steps=state["step"],
        val_prediction_loss=last["val_prediction"],
        val_sigreg=last["val_sigreg"],
        val_open_loop_loss=last.get("val_open_loop"),
        copy_last_baseline=last["copy_last_baseline"],
        training={"fit": {k: state.get(k) for k in ("precision", "parts", "seconds")}},
    )
    save_checkpoint(model, out, record)
    write_provenance(out, record)
    print(json.dumps(record, indent=1))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m pytest_wmrobust.models.lewm.train", description=__doc__.splitlines()[0]
    )
    parser.add_argument("stage", choices=("fit", "export"))
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--run", type=Path, required=True)
    parser.add_argument("--steps", type=int, default=4000)
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--lr", type=float, default=1e-3)
    parser.add_argument("--rollout", type=int, default=2, help="open-loop steps in the loss (0 = teacher forcing only)")
    parser.add_argument("--out", type=Path, help="export: checkpoint file to write")
    parser.add_argument("--eval", type=Path, default=None, help="export: clean-success JSON from closed_loop --out")
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument(
        "--precision",
        default="auto",
        choices=PRECISIONS,
        help="auto (bf16 autocast where the CPU has AMX, else fp32), fp32 or bf16",
    )
    parser.add_argument("--image-size", type=int, default=None, help="input size (default: the data's)")
    parser.add_argument("--patch", type=int, default=None, help="patch size (default: a quarter of the input)")
    args = parser.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    data, run = Dataset(args.data), RunFolder(args.run)
    if args.stage == "fit":
        size = args.image_size or int(data.manifest["image_size"])
        cfg = LeWMConfig(image_size=size, patch=args.patch or size // 4)
        train(data, run, cfg, args.steps, args.batch, args.lr, args.rollout, resolve_precision(args.precision))
    else:
        if args.out is None:
            parser.error("export needs --out")
        export(data, run, LeWMConfig(), args.out, argv if argv is not None else sys.argv[1:], args.eval)


if __name__ == "__main__":
    main()
