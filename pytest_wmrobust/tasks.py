"""Fixed task sets: cuts of scripted-oracle trajectories, stored under ``fixtures/tasksets/``.

    python -m pytest_wmrobust.tasks build --env scene-drawer --n 50 --seed 0
    python -m pytest_wmrobust.tasks frames --env scene-drawer --render ogbench  # see frame_digests

A task (method section 3) is a pre-roll of ``preroll`` env steps ending at the
start state, and the goal ``goal_offset`` steps later on the same oracle
trajectory. Stored: every pre-roll state and action (frames are re-rendered
from states, which is exact), the goal state, the oracle's actions from start
to goal (replaying them must reach success: the goal is reachable), and digests
of the start and goal frames (rendering is checked against them). The success
rule (tolerance) and the episode budget belong to the task set, not the planner.
Episodes are drawn from seeds disjoint from the training data's.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import sys
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from . import registry
from .atomic import write_bytes_atomic
from .progress import Progress
from .seeding import stable_seed

T = TypeVar("T")

if TYPE_CHECKING:  # the envs import mujoco
    from .envs.manip_env import ManipEnv
    from .envs.state import EnvState

FORMAT_VERSION = 1
ENVS = ("scene-drawer", "cube")
MAX_DRAWS = (
    50  # oracle episodes drawn per task before the build gives up (the shipped sets drew 96 and 50 for 50 tasks)
)


class TaskSetError(ValueError):
    """A task-set file is missing, corrupted or of another format."""


@dataclass(frozen=True)
class Task:
    """One start-goal task with its pre-roll (states are ``envs.EnvState``)."""

    index: int
    id: str
    preroll_states: list[EnvState]  # preroll + 1 states; the last is the start
    preroll_actions: np.ndarray  # (preroll, 5)
    goal_state: EnvState
    oracle_actions: np.ndarray  # (goal_offset, 5) from start to goal
    start_frame_sha: str
    goal_frame_sha: str
    direction: str  # scene-drawer: "open" or "close"; cube: "move"

    @property
    def start_state(self) -> EnvState:
        return self.preroll_states[-1]


@dataclass(frozen=True)
class TaskSet:
    """A loaded task set: its tasks and the rules they are judged by."""

    env: str
    tasks: list[Task]
    meta: dict
    version: str  # sha256 of the file: identifies the task set in reports and caches

    @property
    def budget(self) -> int:
        return int(self.meta["budget"])

    @property
    def tolerance(self) -> float:
        return float(self.meta["tolerance"])

    @property
    def simulator(self) -> dict:
        """The simulator stack the set was built with (``stack.simulator()``; older sets recorded mujoco alone)."""
        return self.meta.get("stack") or {"mujoco": self.meta.get("mujoco")}

    def __len__(self) -> int:
        return len(self.tasks)


def shipped_path(env: str) -> Path:
    """The committed task set of ``env`` (``fixtures/tasksets/<env>.npz``)."""
    from . import fixtures

    return Path(fixtures.__file__).parent / "tasksets" / f"{env}.npz"


def frame_sha(frame: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(frame).tobytes()).hexdigest()


def load(env_or_path: str | Path) -> TaskSet:
    """The shipped task set of an env name, or the file at a path; ``TaskSetError`` when unreadable."""
    from .envs.state import EnvState

    path = shipped_path(env_or_path) if env_or_path in ENVS else Path(env_or_path)
    if not path.is_file():
        raise TaskSetError(f"task set {path} does not exist (envs with shipped task sets: {', '.join(ENVS)})")
    raw = path.read_bytes()
    try:
        with np.load(io.BytesIO(raw)) as npz:
            arrays = {k: npz[k] for k in npz.files}
        meta = json.loads(str(arrays.pop("meta")))
    except (zipfile.BadZipFile, ValueError, KeyError, OSError, EOFError) as err:
        raise TaskSetError(f"{path}: corrupted or truncated task set ({type(err).__name__}: {err})") from None
    if meta.get("format_version") != FORMAT_VERSION:
        raise TaskSetError(f"{path}: format version {meta.get('format_version')}, this package reads {FORMAT_VERSION}")
    n, p = meta["n"], meta["preroll"]
    pre = EnvState.unstack(arrays, "preroll_")
    goals = EnvState.unstack(arrays, "goal_")
    if len(pre) != n * (p + 1) or len(goals) != n:
        raise TaskSetError(
            f"{path}: holds {len(goals)} goals and {len(pre)} pre-roll states, meta says n={n}, preroll={p}"
        )
    tasks = [
        Task(
            i,
            f"{meta['env']}-{i:03d}",
            pre[i * (p + 1) : (i + 1) * (p + 1)],
            arrays["preroll_actions"][i],
            goals[i],
            arrays["oracle_actions"][i],
            str(arrays["start_sha"][i]),
            str(arrays["goal_sha"][i]),
            str(arrays["direction"][i]),
        )
        for i in range(n)
    ]
    return TaskSet(meta["env"], tasks, meta, hashlib.sha256(raw).hexdigest())


def pick(items: Sequence[T], choice: int | tuple[int, ...] | None) -> list[T]:
    """The tasks of a run (of a task set, or recorded start points): all (``None``), the first N, or the numbered."""
    if isinstance(choice, tuple):
        return [items[i] for i in choice]
    return list(items[: choice or len(items)])


def _trajectory(
    env: ManipEnv, rng: np.random.Generator, noise: float, max_steps: int
) -> tuple[list[EnvState], np.ndarray]:
    """States and actions of one seeded two-motion oracle episode (as the training data's, other seeds)."""
    from .data import oracle_actions

    env.reset(int(rng.integers(2**31)))
    states, actions = [env.get_state()], []
    for action in oracle_actions(env, rng, noise, max_steps):
        action = action.astype(np.float32)  # stored as float32, so step with exactly what is stored
        env.step(action)
        states.append(env.get_state())
        actions.append(action)
    return states, np.stack(actions)


def _direction(env_name: str, start: np.ndarray, goal: np.ndarray) -> str:
    if env_name != "scene-drawer":
        return "move"
    return "open" if goal[0] < start[0] else "close"


def build(
    env_name: str,
    n: int,
    seed: int = 0,
    preroll: int = 30,
    goal_offset: int = 20,
    budget: int = 50,
    tolerance: float = 0.04,
    noise: float = 0.1,
    out: Path | None = None,
    command: str = "",
) -> Path:
    """Build and write the task set of ``env_name`` (``n`` tasks, half opening and half closing for the drawer)."""
    from . import envs

    env = envs.make(env_name)
    out = out or shipped_path(env_name)
    directions = ["open", "close"] * (n // 2) + ["open"] * (n % 2) if env_name == "scene-drawer" else ["move"] * n
    pre_states, goal_states, pre_actions, oracle_actions, start_sha, goal_sha, dirs = [], [], [], [], [], [], []
    attempts = 0
    with Progress(n, "tasks", f"build {env_name}") as bar:
        for i, direction in enumerate(directions):
            for _ in range(MAX_DRAWS):
                attempts += 1
                rng = np.random.default_rng(stable_seed(seed, env_name, "task", i, attempts))
                states, actions = _trajectory(env, rng, noise, max_steps=300)
                objects = np.stack([env.object_position(s) for s in states])
                eligible = [
                    t
                    for t in range(preroll, len(actions) - goal_offset + 1)
                    if np.linalg.norm(objects[t + goal_offset] - objects[t]) > max(2 * tolerance, 0.08)
                    and _direction(env_name, objects[t], objects[t + goal_offset]) == direction
                ]
                if eligible:
                    break
            else:
                raise TaskSetError(
                    f"build {env_name}: task {i} ({direction}): none of {MAX_DRAWS} oracle episodes has a "
                    f"start {preroll} steps in whose goal {goal_offset} steps later moved the object "
                    "far enough (is the oracle failing in this env?)"
                )
            t = int(rng.choice(eligible))
            pre_states += states[t - preroll : t + 1]
            goal_states.append(states[t + goal_offset])
            pre_actions.append(actions[t - preroll : t])
            oracle_actions.append(actions[t : t + goal_offset])
            start_sha.append(frame_sha(env.reset_to(states[t])))
            goal_sha.append(frame_sha(env.reset_to(states[t + goal_offset])))
            dirs.append(direction)
            bar.update(1)
    from . import stack
    from .envs.state import EnvState

    meta = {
        "format_version": FORMAT_VERSION,
        "env": env_name,
        "n": n,
        "seed": seed,
        "preroll": preroll,
        "goal_offset": goal_offset,
        "budget": budget,
        "tolerance": tolerance,
        "noise": noise,
        "command": command,
        "stack": stack.simulator(),
        "attempts": attempts,
    }
    buf = io.BytesIO()
    arrays: dict[str, Any] = {  # Any: numpy's stub would match ** against savez's allow_pickle flag
        "meta": np.array(json.dumps(meta)),
        "preroll_actions": np.stack(pre_actions),
        "oracle_actions": np.stack(oracle_actions),
        "start_sha": np.array(start_sha),
        "goal_sha": np.array(goal_sha),
        "direction": np.array(dirs),
        **EnvState.stack(pre_states, "preroll_"),
        **EnvState.stack(goal_states, "goal_"),
    }
    np.savez_compressed(buf, **arrays)
    write_bytes_atomic(out, buf.getvalue())
    print(
        f"build {env_name}: {n} tasks ({attempts} oracle episodes drawn) -> {out} ({out.stat().st_size / 1e3:.0f} kB)"
    )
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m pytest_wmrobust.tasks", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="generate a task set from OGBench's scripted oracles")
    b.add_argument("--env", required=True, choices=ENVS)
    b.add_argument("--n", type=int, default=50)
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--out", type=Path, default=None, help="default: the shipped fixtures/tasksets/<env>.npz")
    f = sub.add_parser(
        "frames",
        help="write a shipped task set's frame digests in another render (a sidecar file "
        "beside it; the fast digests are in the task set itself)",
    )
    f.add_argument("--env", required=True, choices=ENVS)
    f.add_argument("--render", required=True, choices=[r for r in registry.RENDERS if r != "fast"])
    f.add_argument("--n", type=int, default=None, help="only the first N tasks (default: all)")
    f.add_argument(
        "--out", type=Path, default=None, help="default: the shipped fixtures/tasksets/<env>.<render>-frames.json"
    )
    s = sub.add_parser("show", help="summarise a task set")
    s.add_argument("env_or_path")
    args = parser.parse_args(argv)
    command = "python -m pytest_wmrobust.tasks " + " ".join(sys.argv[1:] if argv is None else argv)
    if args.command == "build":
        build(args.env, args.n, args.seed, out=args.out, command=command)
    elif args.command == "frames":
        from . import frame_digests

        frame_digests.build(args.env, args.render, args.n, args.out, command)
    else:
        ts = load(args.env_or_path)
        print(json.dumps(ts.meta, indent=1), f"\n{len(ts)} tasks, version {ts.version[:12]}")


if __name__ == "__main__":
    main()
