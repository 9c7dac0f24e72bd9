"""Median milliseconds per 224x224 frame for both envs: OGBench's default quality, then each fast
setting added cumulatively, measured side by side (interleaved rounds) on one core.

The first row is ``--wm-render ogbench``, the last ``--wm-render fast`` (the default).

    python benchmarks/bench_render.py [--rounds 8] [--frames 5]

Also prints each setting's mean absolute pixel difference to the default render of the same states.
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import replace

import numpy as np

import pytest_wmrobust.envs as envs  # chooses the GL backend and LP_NUM_THREADS=0 before mujoco loads

STEPS = [
    ("OGBench default (= --wm-render ogbench)", envs.RENDERS["ogbench"]),
    ("+ shadow map 1024", replace(envs.OGBENCH_DEFAULT, shadowsize=1024)),
    ("+ shadows off", replace(envs.OGBENCH_DEFAULT, shadowsize=1024, shadows=False)),
    ("+ multisampling off", replace(envs.OGBENCH_DEFAULT, shadowsize=1024, shadows=False, offsamples=0)),
    ("+ robot meshes at 10% (= --wm-render fast)", envs.RENDERS["fast"]),
]


def bench_env(name: str, rounds: int, frames: int) -> list[tuple[str, float, float]]:
    """(label, median ms per frame, mean |pixel - default|) per cumulative setting."""
    built = [envs.make(name, settings, seed=0) for _, settings in STEPS]
    rng = np.random.default_rng(0)
    for _ in range(10):  # move the arm off its start pose so the frames are not trivial
        built[0].step(rng.uniform(-1, 1, envs.ManipEnv.action_dim))
    state = built[0].get_state()
    shown = [env.reset_to(state) for env in built]
    times: list[list[float]] = [[] for _ in built]
    for _ in range(rounds):
        for env, samples in zip(built, times, strict=True):
            for _ in range(frames):
                start = time.perf_counter()
                env.render()
                samples.append(time.perf_counter() - start)
    for env in built:
        env.close()
    return [
        (label, 1000 * float(np.median(samples)), float(np.abs(frame.astype(int) - shown[0]).mean()))
        for (label, _), samples, frame in zip(STEPS, times, shown, strict=True)
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=8)
    parser.add_argument("--frames", type=int, default=5)
    args = parser.parse_args()
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core
    print(f"backend MUJOCO_GL={os.environ.get('MUJOCO_GL')}  LP_NUM_THREADS={os.environ.get('LP_NUM_THREADS')}")
    results = {name: bench_env(name, args.rounds, args.frames) for name in envs.ENV_NAMES}
    header = "".join(f" | {name + ' ms':>16} | {'px diff':>7}" for name in results)
    print(f"{'setting (cumulative)':<44}{header}")
    for i, (label, _) in enumerate(STEPS):
        row = "".join(f" | {results[n][i][1]:>16.1f} | {results[n][i][2]:>7.2f}" for n in results)
        print(f"{label:<44}{row}")


if __name__ == "__main__":
    main()
