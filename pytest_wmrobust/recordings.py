"""Recorded episodes: Stages 1-3 measured on logs instead of simulator tasks (``--wm-episodes DIR``).

A folder of ``.npz`` files, one episode each (read in name order):

* ``frames``: (T, H, W, 3) uint8, the camera at its own resolution, one frame per control step;
* ``actions``: (T, A) float32, the action executed after each frame (the last one is never used);
* ``proprio`` (optional): (T, P) float32, proprioception at each frame;
* ``goal_frame`` / ``goal_proprio`` (optional): a goal recorded for the whole episode; without it the goal of a
  start point is the recorded frame ``goal_offset`` steps later;
* ``fps``, ``frameskip`` (optional scalars): metadata, kept in the report.

Start points: every ``stride``-th step counted back from the last step that has a goal, down to the first with a
full history window behind it (``(history - 1) x frameskip`` steps). Each is a *recorded start*: the frames,
proprioception and executed actions up to it, the goal frame, and an id ``<file stem>@<step>``. The model sees
exactly what a simulator task gives it (a pre-roll ending at the start, and a goal), so Stages 1-3 are computed
by the same code; there is no closed loop, so Stage 4 is not measured.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .atomic import write_atomic

GOAL_OFFSET = 20  # steps from a start point to its goal frame, when the episode records no goal of its own
STRIDE = 10  # steps between start points


class EpisodeError(ValueError):
    """A recorded episode is malformed: says which file and which field, and what is allowed."""


@dataclass(frozen=True)
class Recording:
    """One recorded episode, validated."""

    path: Path
    frames: np.ndarray  # (T, H, W, 3) uint8
    actions: np.ndarray  # (T, A) float32
    proprio: np.ndarray | None  # (T, P) float32
    goal_frame: np.ndarray | None  # (H, W, 3) uint8: the episode's own goal, if it records one
    goal_proprio: np.ndarray | None  # (P,) float32
    meta: dict  # fps, frameskip as recorded (absent: not recorded)
    digest: str  # sha256 of the file: identifies the episode in reports and caches

    @property
    def name(self) -> str:
        return self.path.stem


@dataclass(frozen=True)
class RecordedStart:
    """A start point of a recorded episode: what Stages 1-3 need, as a simulator task would give it."""

    recording: Recording
    t: int  # the start step
    goal_offset: int = GOAL_OFFSET  # steps to the goal frame when the episode records no goal of its own

    @property
    def id(self) -> str:
        return f"{self.recording.name}@{self.t}"

    @property
    def frames(self) -> np.ndarray:
        """The pre-roll: every frame up to and including the start (the stream's history)."""
        return self.recording.frames[: self.t + 1]

    @property
    def proprio(self) -> np.ndarray | None:
        p = self.recording.proprio
        return None if p is None else p[: self.t + 1]

    @property
    def actions(self) -> np.ndarray:
        """The actions executed before the start (one per pre-roll step)."""
        return self.recording.actions[: self.t]

    @property
    def goal(self) -> tuple[np.ndarray, np.ndarray | None]:
        """The goal frame and proprioception: the episode's own goal, else the frame ``goal_offset`` steps on."""
        r = self.recording
        if r.goal_frame is not None:
            return r.goal_frame, r.goal_proprio
        i = self.t + self.goal_offset
        return r.frames[i], None if r.proprio is None else r.proprio[i]


def _field(data: np.lib.npyio.NpzFile, path: Path, name: str, required: bool) -> np.ndarray | None:
    if name not in data.files:
        if required:
            raise EpisodeError(
                f"{path}: no field {name!r}; an episode has {', '.join(REQUIRED)} (and optionally "
                f"{', '.join(OPTIONAL)}), it has {', '.join(data.files) or 'none'}"
            )
        return None
    try:
        return data[name]
    except ValueError as err:  # an object array needs pickle, which is never loaded
        raise EpisodeError(f"{path}: field {name!r} cannot be read without running code ({err})") from None


REQUIRED = ("frames", "actions")
OPTIONAL = ("proprio", "goal_frame", "goal_proprio", "fps", "frameskip")


def read(path: Path) -> Recording:
    """One episode file, validated field by field (shapes, dtypes, finite values)."""
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as err:
        raise EpisodeError(f"{path}: not a readable .npz episode ({err})") from None
    with data:
        frames = _field(data, path, "frames", True)
        actions = _field(data, path, "actions", True)
        proprio = _field(data, path, "proprio", False)
        goal_frame = _field(data, path, "goal_frame", False)
        goal_proprio = _field(data, path, "goal_proprio", False)
        meta = {k: _scalar(data, path, k) for k in ("fps", "frameskip") if k in data.files}
    assert frames is not None and actions is not None
    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
        raise EpisodeError(f"{path}: frames must be (T, H, W, 3) uint8, got {frames.shape} {frames.dtype}")
    steps = len(frames)
    actions = _floats(path, "actions", actions, (steps,))
    if proprio is not None:
        proprio = _floats(path, "proprio", proprio, (steps,))
    if goal_frame is not None and (goal_frame.shape != frames.shape[1:] or goal_frame.dtype != np.uint8):
        raise EpisodeError(
            f"{path}: goal_frame must be one frame like the others, {frames.shape[1:]} uint8, got "
            f"{goal_frame.shape} {goal_frame.dtype}"
        )
    if (goal_proprio is None) != (goal_frame is None or proprio is None):
        raise EpisodeError(f"{path}: goal_proprio goes with goal_frame when the episode records proprio")
    if goal_proprio is not None:
        assert proprio is not None
        goal_proprio = _floats(path, "goal_proprio", goal_proprio[None], (1,))[0]
        if goal_proprio.shape != proprio.shape[1:]:
            raise EpisodeError(f"{path}: goal_proprio has {goal_proprio.shape} values, proprio {proprio.shape[1:]}")
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    return Recording(path, frames, actions, proprio, goal_frame, goal_proprio, meta, digest)


def _floats(path: Path, name: str, values: np.ndarray, rows: tuple[int]) -> np.ndarray:
    if values.ndim != 2 or values.shape[0] != rows[0] or not np.issubdtype(values.dtype, np.number):
        want = f"({rows[0]}, n) numbers, one row per frame" if rows[0] > 1 or name != "goal_proprio" else "(P,)"
        raise EpisodeError(f"{path}: {name} must be {want}, got {values.shape} {values.dtype}")
    if not np.isfinite(values).all():
        row = int(np.argwhere(~np.isfinite(values))[0][0])
        raise EpisodeError(f"{path}: {name} has a non-finite value at row {row}")
    return values.astype(np.float32)


def _scalar(data: np.lib.npyio.NpzFile, path: Path, name: str) -> float:
    value = data[name]
    if value.shape != () or not np.issubdtype(value.dtype, np.number) or not np.isfinite(value) or value <= 0:
        raise EpisodeError(f"{path}: {name} must be one positive number, got {value!r}")
    return float(value)


def load_folder(folder: Path) -> list[Recording]:
    """Every ``.npz`` episode of ``folder``, in name order (a folder without one is an error, not an empty run)."""
    if not folder.is_dir():
        raise EpisodeError(f"--wm-episodes {folder}: not a folder of .npz episodes")
    files = sorted(folder.glob("*.npz"))
    if not files:
        raise EpisodeError(f"--wm-episodes {folder}: no .npz episode in it (format: pytest_wmrobust.recordings)")
    recordings = [read(f) for f in files]
    shapes = {r.frames.shape[1:] for r in recordings}
    if len(shapes) > 1:
        raise EpisodeError(f"--wm-episodes {folder}: episodes differ in frame size ({sorted(shapes)}); use one camera")
    return recordings


def starts(
    recordings: list[Recording], history: int, frameskip: int, stride: int = STRIDE, goal_offset: int = GOAL_OFFSET
) -> list[RecordedStart]:
    """The start points of every episode (see the module docstring), episode by episode, earliest first."""
    first = (history - 1) * frameskip
    out = []
    for r in recordings:
        last = len(r.frames) - 1 - (0 if r.goal_frame is not None else goal_offset)
        points = list(range(last, first - 1, -stride))[::-1]
        out += [RecordedStart(r, t, goal_offset) for t in points]
    if not out:
        need = first + 1 + goal_offset
        raise EpisodeError(
            f"no episode is long enough for a start point: each needs at least {need} frames ({first} of history "
            f"before the start, the goal {goal_offset} steps after it), or a recorded goal_frame"
        )
    return out


def check_actions(recordings: list[Recording], action_dim: int, model: str) -> None:
    """The episodes act in the model's action space (else the executed actions mean nothing to it)."""
    for r in recordings:
        if r.actions.shape[1] != action_dim:
            raise EpisodeError(
                f"{r.path}: actions have {r.actions.shape[1]} columns; the model {model} acts in {action_dim}"
            )


def version(recordings: list[Recording]) -> str:
    """One digest for the whole recorded set (as a task set's version): its files' digests, in order."""
    return hashlib.sha256("".join(r.digest for r in recordings).encode()).hexdigest()


def write(
    path: Path, frames: np.ndarray, actions: np.ndarray, proprio: np.ndarray | None = None, **extra: object
) -> None:
    """An episode file in this format (compressed), e.g. to record the simulator's own episodes."""
    fields: dict[str, np.ndarray] = {"frames": np.asarray(frames, np.uint8), "actions": np.asarray(actions, np.float32)}
    if proprio is not None:
        fields["proprio"] = np.asarray(proprio, np.float32)
    fields |= {k: np.asarray(v) for k, v in extra.items()}
    write_atomic(path, lambda f: np.savez_compressed(f, **fields))  # type: ignore[arg-type]  # stubs: allow_pickle


def record_tasks(env_name: str, numbers: list[int], out: Path) -> list[Path]:
    """The simulator's own tasks as recorded episodes: each task's pre-roll (frames, proprioception, actions)
    rendered as the simulator path renders it, and its goal as ``goal_frame``, so the start point at the last
    frame is exactly the task (the equivalence test)."""
    from . import envs, tasks

    env, taskset = envs.make(env_name), tasks.load(env_name)
    paths = []
    for i in numbers:
        task = taskset.tasks[i]
        rendered = [(env.reset_to(s), env.proprio()) for s in task.preroll_states]
        goal_frame = env.reset_to(task.goal_state)
        actions = np.concatenate([task.preroll_actions, np.zeros((1, task.preroll_actions.shape[1]))])  # last unused
        path = out / f"{task.id}.npz"
        write(
            path,
            np.stack([f for f, _ in rendered]),
            actions,
            np.stack([p for _, p in rendered]),
            goal_frame=goal_frame,
            goal_proprio=env.proprio(),
            frameskip=5,
        )
        paths.append(path)
    return paths


def record_oracle(env_name: str, episodes: int, seed: int, out: Path, max_steps: int = 120) -> list[Path]:
    """Seeded oracle episodes at camera resolution (the data collector's motions), as a robot's logs would be:
    frames, proprioception and the executed actions; goals are the frames ``goal_offset`` steps later."""
    from . import envs
    from .data import oracle_actions

    env, rng = envs.make(env_name), np.random.default_rng(seed)
    paths = []
    for k in range(episodes):
        frames = [env.reset(int(rng.integers(2**31)))]
        proprio, actions = [env.proprio()], []
        for action in oracle_actions(env, rng, 0.1, max_steps):
            action = action.astype(np.float32)
            frames.append(env.step(action))
            proprio.append(env.proprio())
            actions.append(action)
        actions.append(np.zeros_like(actions[-1]))  # after the last frame: never used
        path = out / f"{env_name}-oracle-{k:02d}.npz"
        write(path, np.stack(frames), np.stack(actions), np.stack(proprio), frameskip=5)
        paths.append(path)
    return paths


def main(argv: list[str] | None = None) -> None:
    """``python -m pytest_wmrobust.recordings tasks|oracle ...``: record simulator episodes in this format."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m pytest_wmrobust.recordings", description=main.__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    t = sub.add_parser("tasks", help="task-set tasks: pre-roll and goal (the simulator path's first planning call)")
    t.add_argument("--tasks", default="0", help="task numbers, comma-separated")
    o = sub.add_parser("oracle", help="seeded oracle episodes at camera resolution")
    o.add_argument("--episodes", type=int, default=3)
    o.add_argument("--seed", type=int, default=0)
    o.add_argument("--max-steps", type=int, default=120)
    for p in (t, o):
        p.add_argument("--env", default="scene-drawer", choices=["scene-drawer", "cube"])
        p.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.command == "tasks":
        paths = record_tasks(args.env, [int(i) for i in args.tasks.split(",")], args.out)
    else:
        paths = record_oracle(args.env, args.episodes, args.seed, args.out, args.max_steps)
    for path in paths:
        print(f"{path} ({path.stat().st_size / 1e6:.1f} MB)")


if __name__ == "__main__":
    main()
