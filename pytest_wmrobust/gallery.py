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
        visual.append(
            _label(stream.planning_window().frames[-1], name + (" (p=1)" if name == "transient_occlusion" else ""))
        )
    rows = [np.concatenate(visual[:3], 1), np.concatenate(visual[3:], 1)]
    for temporal_name in (None, *degradations.TEMPORAL):
        stream = SensingStream(
            None if temporal_name is None else degradations.make(temporal_name), seed=seed, task_id=task.id
        )
        stream.prefill(frames)
        w = stream.planning_window()
        small = [cv2.resize(f, (112, 112), interpolation=cv2.INTER_AREA) for f in w.frames]
        marked = zip(small, w.indices, w.corrupted, strict=True)
        tiles = [_label(f, f"t={i}" + ("*" if bad else "")) for f, i, bad in marked]
        strip = _label(np.concatenate(tiles, 1), temporal_name or "clean window")
        rows.append(strip)
    width = max(r.shape[1] for r in rows[2:])
    temporal = [_pad_right(r, width) for r in rows[2:]]
    pairs = [
        np.concatenate([temporal[i], temporal[i + 1]], 1)
        if i + 1 < len(temporal)
        else np.concatenate([temporal[i], np.full_like(temporal[i], 255)], 1)
        for i in range(0, len(temporal), 2)
    ]
    full = max(rows[0].shape[1], pairs[0].shape[1])
    return np.concatenate([_pad_right(r, full) for r in rows[:2] + pairs], 0)


def _pad_right(row: np.ndarray, width: int) -> np.ndarray:
    """``row`` (h, w, 3) widened to ``width`` with white on the right, so rows of tiles stack."""
    return np.concatenate([row, np.full((row.shape[0], width - row.shape[1], 3), 255, np.uint8)], 1)


def window_pair(clean: Window, seen: Window, title: str, note: str = "", size: int = 112) -> bytes:
    """JPEG of one first-call history window: clean sensing above, what the model saw below (``*``: corrupted entry).

    JPEG, not PNG: a quarter of the size for rendered scenes, and the picture is for looking at, not measuring.
    """

    def strip(window: Window, label: str) -> np.ndarray:
        small = [cv2.resize(f, (size, size), interpolation=cv2.INTER_AREA) for f in window.frames]
        marked = zip(small, window.indices, window.corrupted, strict=True)
        tiles = [_label(f, f"t={i}" + ("*" if bad else "")) for f, i, bad in marked]
        return _label(np.concatenate(tiles, 1), label)

    picture = np.concatenate([strip(clean, "clean sensing"), strip(seen, "what the model saw")], 0)
    for line in reversed([title, note] if note else [title]):
        picture = _label(picture, line)
    _, jpeg = cv2.imencode(".jpg", picture[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 85])
    return jpeg.tobytes()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m pytest_wmrobust.gallery", description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="scene-drawer")
    parser.add_argument("--task", type=int, default=0)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    _, png = cv2.imencode(".png", gallery(args.env, args.task)[:, :, ::-1])
    write_bytes_atomic(args.out, png.tobytes())
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
