"""A task set's frame digests in another render than ``fast``: a sidecar file beside the task set.

    python -m pytest_wmrobust.tasks frames --env scene-drawer --render ogbench

A task set's npz holds the sha256 of its start and goal frames rendered ``fast``, and is never rewritten
for another render (its sha256 is its version). ``fixtures/tasksets/<env>.<render>-frames.json`` holds them
for ``render``: per task, the start and goal frame digests, with the simulator stack they were rendered on
(``stack.simulator(render)``) and the version of the task set they belong to. A run with ``--wm-render``
other than fast checks its start frames against them before planning.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from . import tasks
from .atomic import write_text_atomic
from .progress import Progress

FORMAT_VERSION = 1


@dataclass(frozen=True)
class FrameDigests:
    """A loaded sidecar: frame digests by task id, and what they were made with."""

    env: str
    render: str
    taskset_version: str
    simulator: dict  # stack.simulator(render) of the install that rendered them
    start: dict[str, str]  # task id -> sha256 of its start frame
    goal: dict[str, str]  # task id -> sha256 of its goal frame


def sidecar_path(env: str, render: str) -> Path:
    """Where the shipped task set of ``env`` keeps its ``render`` digests (beside ``<env>.npz``)."""
    return tasks.shipped_path(env).with_suffix(f".{render}-frames.json")


def build_command(env: str, render: str) -> str:
    """The command that (re)writes the shipped sidecar, for error messages."""
    return f"python -m pytest_wmrobust.tasks frames --env {env} --render {render}"


def render_digests(taskset: tasks.TaskSet, render: str, picked: list[tasks.Task]) -> list[dict]:
    """Each picked task's start and goal frame digests, rendered now with the ``render`` settings."""
    from . import envs

    env = envs.make(taskset.env, envs.RENDERS[render])
    out = []
    try:
        with Progress(len(picked), "tasks", f"frames {taskset.env} ({render})") as bar:
            for task in picked:
                out.append(
                    {
                        "task": task.id,
                        "start_frame_sha": tasks.frame_sha(env.reset_to(task.start_state)),
                        "goal_frame_sha": tasks.frame_sha(env.reset_to(task.goal_state)),
                    }
                )
                bar.update(1)
    finally:
        env.close()
    return out


def build(env: str, render: str, n: int | None = None, out: Path | None = None, command: str = "") -> Path:
    """Render the shipped task set of ``env`` (its first ``n`` tasks; default all) and write its sidecar atomically."""
    from . import stack

    taskset = tasks.load(env)
    out = out or sidecar_path(env, render)
    digests = render_digests(taskset, render, tasks.pick(taskset.tasks, n))
    record = {
        "format_version": FORMAT_VERSION,
        "env": env,
        "render": render,
        "taskset_version": taskset.version,
        "stack": stack.simulator(render),
        "command": command,
        "tasks": digests,
    }
    write_text_atomic(out, json.dumps(record, indent=1) + "\n")
    print(f"frames {env} ({render}): {len(digests)} tasks of task set {taskset.version[:12]} -> {out}")
    return out


def load(taskset: tasks.TaskSet, render: str, path: Path | None = None) -> FrameDigests:
    """The ``render`` digests of ``taskset`` (default: its shipped sidecar); ``TaskSetError`` says how to build them."""
    path = path or sidecar_path(taskset.env, render)
    remedy = f"build them with {build_command(taskset.env, render)}"
    if not path.is_file():
        raise tasks.TaskSetError(f"{taskset.env} task set: no {render} frame digests ({path} does not exist); {remedy}")
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
        rows = record["tasks"]
        start = {r["task"]: str(r["start_frame_sha"]) for r in rows}
        goal = {r["task"]: str(r["goal_frame_sha"]) for r in rows}
        found = {k: record[k] for k in ("format_version", "env", "render", "taskset_version")}
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as err:
        raise tasks.TaskSetError(f"{path}: not a frame-digest file ({type(err).__name__}: {err}); {remedy}") from None
    wanted = {
        "format_version": FORMAT_VERSION,
        "env": taskset.env,
        "render": render,
        "taskset_version": taskset.version,
    }
    differ = [f"{k} {found[k]!r} (wanted {wanted[k]!r})" for k in wanted if found[k] != wanted[k]]
    if differ:
        raise tasks.TaskSetError(f"{path}: digests of another task set or render: {'; '.join(differ)}; {remedy}")
    return FrameDigests(taskset.env, render, taskset.version, record.get("stack") or {}, start, goal)
