"""Per-frame cost of every visual operator at 224x224 on one core, and of a stream window.

    python benchmarks/bench_degradations.py [--frames 500]

Prints the median (and 90th percentile) milliseconds per call; all operators are
timed in one run, interleaved, on the same frames. Episode set-up (water-drop
maps, kernels) is timed separately: it happens once per episode, not per frame.
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from pytest_wmrobust import degradations
from pytest_wmrobust.sensing import SensingStream


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=500, help="timed frames per operator")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    rng = np.random.default_rng(0)
    # Smooth random frames (like a rendered scene) rather than white noise.
    frames = [cv2.GaussianBlur(rng.integers(0, 256, (224, 224, 3), dtype=np.uint8), (9, 9), 0) for _ in range(16)]
    shape = frames[0].shape
    setup: dict[str, float] = {}
    episodes = {}
    for name in degradations.VISUAL:
        start = time.perf_counter()
        episodes[name] = degradations.make(name).episode(0, shape)
        setup[name] = (time.perf_counter() - start) * 1e3
    times: dict[str, list[float]] = {name: [] for name in episodes}
    for i in range(args.frames):
        frame = frames[i % len(frames)]
        for name, episode in episodes.items():
            start = time.perf_counter()
            episode.apply(frame, i)
            times[name].append((time.perf_counter() - start) * 1e3)
    print(f"visual operators, 224x224x3 uint8, one thread, {args.frames} frames each")
    print(f"{'condition':<22}{'median ms':>10}{'p90 ms':>9}{'setup ms':>10}")
    for name, t in times.items():
        print(f"{name:<22}{np.median(t):>10.3f}{np.percentile(t, 90):>9.3f}{setup[name]:>10.2f}")
    window_times = []
    for name in degradations.CONDITIONS:
        stream = SensingStream(degradations.make(name), seed=0)
        stream.prefill(np.stack(frames * 2))
        for frame in frames * 4:
            stream.push(frame)
            start = time.perf_counter()
            stream.planning_window()
            window_times.append((time.perf_counter() - start) * 1e3)
    print(f"SensingStream.planning_window() (3 entries, any condition): median {np.median(window_times):.3f} ms")


if __name__ == "__main__":
    main()
