"""One full CEM plan (300 samples x 30 iterations x horizon 5) per shipped model, beside its hardware bound.

    python benchmarks/bench_planning.py [--runs dinowm@scene-drawer,lewm@cube] [--threads 1] [--repeats 3]
                                        [--precisions fp32,bf16]

The bound is the same number of raw matrix multiplications of the same shapes
and precision (every Linear layer the predictor runs during the plan, recorded
by forward hooks on one CEM iteration's rollout, replayed as bare ``torch.mm``),
timed in the same run: the ratio says how much the model code adds on top of
the arithmetic it cannot avoid. Default: every shipped model, as the reference
rollout (fp32, the predictor over the whole window at every step, as it was
trained and as planning ran before the shared-context rollout), then fp32 and
bf16.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
import torch

from pytest_wmrobust.models.rollout import DTYPES
from pytest_wmrobust.planning import CEMPlanner, CEMSettings
from pytest_wmrobust.precision import apply, has_amx
from pytest_wmrobust.wm import load_model

MODELS = Path(__file__).resolve().parents[1] / "models"


def shipped() -> list[str]:
    """``model@env`` for every shipped checkpoint."""
    return [f"{p.parent.name}@{p.stem}" for p in sorted(MODELS.glob("*/*.pt"))]


def linear_shapes(
    model, context: torch.Tensor, past: torch.Tensor, samples: int, horizon: int
) -> list[tuple[int, int, int]]:
    """(rows, in, out) of every Linear the predictor runs in one rollout of ``samples`` candidates (one CEM
    iteration)."""
    shapes: list[tuple[int, int, int]] = []
    hooks = [
        m.register_forward_hook(
            lambda m, i, o: shapes.append((i[0].numel() // m.in_features, m.in_features, m.out_features))
        )
        for m in model.predictor.modules()
        if isinstance(m, torch.nn.Linear)
    ]
    try:
        model.rollout(context, past, torch.zeros(samples, horizon, past.shape[-1]))
    finally:
        for h in hooks:
            h.remove()
    return shapes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", default=",".join(shipped()), help="model@env pairs (default: every shipped model)")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--precisions",
        default="reference,fp32,bf16",
        help="what to time: reference (fp32, the whole window every step, as trained), fp32, bf16 (default all)",
    )
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    settings = CEMSettings()
    calls = settings.iterations
    print(
        f"AMX: {has_amx()}; {args.threads} thread(s); CEM {settings.samples}x{settings.iterations}x{settings.horizon}"
    )
    for run in args.runs.split(","):
        spec, _, env = run.partition("@")
        rng = np.random.default_rng(0)
        frames = rng.integers(0, 256, (1, 3, 224, 224, 3), dtype=np.uint8)
        for precision in args.precisions.split(","):
            model = load_model(spec, env)
            proprio_dim = getattr(model.cfg, "proprio_dim", 0)
            proprio = np.zeros((1, 3, proprio_dim), np.float32) if proprio_dim else None
            context = model.encode(frames, proprio)
            goal = model.encode(frames[:, -1:], None if proprio is None else proprio[:, -1:])[:, 0]
            past = torch.zeros(1, model.history - 1, model.frameskip * model.env_action_dim)
            if precision == "reference":
                model.rollout = model.reference_rollout  # type: ignore[method-assign]
            shapes = linear_shapes(model, context, past, settings.samples, settings.horizon)
            apply(model, "fp32" if precision == "reference" else precision)
            planner = CEMPlanner(model, settings)
            dtype = DTYPES.get(precision, torch.float32)
            mats = [(torch.randn(r, i).to(dtype), torch.randn(i, o).to(dtype)) for r, i, o in shapes]
            plan_times, mm_times = [], []
            for rep in range(args.repeats):  # alternate, so both see the same machine state
                start = time.perf_counter()
                planner.plan(context, past, goal, seed=rep)
                plan_times.append(time.perf_counter() - start)
                start = time.perf_counter()
                for _ in range(calls):
                    for a, b in mats:
                        torch.mm(a, b)
                mm_times.append(time.perf_counter() - start)
            flops = 2 * calls * sum(r * i * o for r, i, o in shapes)
            p, m = statistics.median(plan_times), statistics.median(mm_times)
            print(
                f"{spec} on {env}, {precision}: full CEM plan median {p:.2f} s; its {calls * len(shapes)} matmuls "
                f"alone {m:.2f} s ({flops / 1e9:.0f} GFLOP, {flops / m / 1e9:.1f} GFLOP/s)"
                f"; plan / matmuls = {p / m:.2f}"
            )


if __name__ == "__main__":
    main()
