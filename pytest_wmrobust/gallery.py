"""A picture of every condition on a real task: frames before and after each degradation.

    python -m pytest_wmrobust.gallery --env scene-drawer --task 3 --out docs/img/conditions.png

Top rows: the start frame, clean and under each visual condition. Bottom rows:
the 3-entry history window the planner consumes at the start, clean and under
each temporal condition, labelled with the env step each entry shows.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from . import degradations
from .atomic import write_bytes_atomic
from .sensing import SensingStream, Window


def _label(image: np.ndarray, text: str) -> np.ndarray:
    out = np.concatenate([np.full((22, image.shape[1], 3), 255, np.uint8), image], 0)
    cv2.putText(out, text, (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    return out


def gallery(env_name: str, task_index: int, seed: int = 0) -> np.ndarray:
    """The composite RGB picture."""
    from . import envs, tasks

    env, taskset = envs.make(env_name), tasks.load(env_name)
    task = taskset.tasks[task_index]
    frames = np.stack([env.reset_to(s) for s in task.preroll_states])
    visual = [_label(frames[-1], "clean")]
    for name in degradations.VISUAL:
        cond = degradations.make(name, **({"p": 1.0} if name == "transient_occlusion" else {}))
        stream = SensingStream(cond, seed=seed, task_id=task.id)
        stream.prefill(frames)
        visual.append(_label(stream.window().frames[-1], name + (" (p=1)" if name == "transient_occlusion" else "")))
    rows = [np.concatenate(visual[:3], 1), np.concatenate(visual[3:], 1)]
    for name in (None, *degradations.TEMPORAL):
        stream = SensingStream(None if name is None else degradations.make(name), seed=seed, task_id=task.id)
        stream.prefill(frames)
        w = stream.window()
        small = [cv2.resize(f, (112, 112), interpolation=cv2.INTER_AREA) for f in w.frames]
        tiles = [_label(f, f"t={i}" + ("*" if bad else "")) for f, i, bad in zip(small, w.indices, w.corrupted)]
        strip = _label(np.concatenate(tiles, 1), name or "clean window")
        rows.append(strip)
    width = max(r.shape[1] for r in rows[2:])
    pad = lambda r: np.concatenate([r, np.full((r.shape[0], width - r.shape[1], 3), 255, np.uint8)], 1)  # noqa: E731
    temporal = [pad(r) for r in rows[2:]]
    pairs = [np.concatenate([temporal[i], temporal[i + 1]], 1) if i + 1 < len(temporal) else
             np.concatenate([temporal[i], np.full_like(temporal[i], 255)], 1) for i in range(0, len(temporal), 2)]
    full = max(rows[0].shape[1], pairs[0].shape[1])
    widen = lambda r: np.concatenate([r, np.full((r.shape[0], full - r.shape[1], 3), 255, np.uint8)], 1)  # noqa: E731
    return np.concatenate([widen(r) for r in rows[:2] + pairs], 0)


def window_pair(clean: Window, seen: Window, title: str, size: int = 112) -> bytes:
    """PNG of one first-call history window: clean sensing above, what the model saw below (``*``: corrupted entry)."""

    def strip(window: Window, label: str) -> np.ndarray:
        small = [cv2.resize(f, (size, size), interpolation=cv2.INTER_AREA) for f in window.frames]
        tiles = [_label(f, f"t={i}" + ("*" if bad else "")) for f, i, bad in zip(small, window.indices, window.corrupted)]
        return _label(np.concatenate(tiles, 1), label)

    picture = _label(np.concatenate([strip(clean, "clean sensing"), strip(seen, "what the model saw")], 0), title)
    ok, png = cv2.imencode(".png", picture[:, :, ::-1])
    return png.tobytes()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m pytest_wmrobust.gallery", description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="scene-drawer")
    parser.add_argument("--task", type=int, default=0)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    ok, png = cv2.imencode(".png", gallery(args.env, args.task)[:, :, ::-1])
    write_bytes_atomic(args.out, png.tobytes())
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
