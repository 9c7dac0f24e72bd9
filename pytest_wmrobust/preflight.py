"""Checks an active run makes once, at start and before any planning, so bad input is one usage error.

Run by the plugin in the controller (or the only process): the report folder,
task numbers, the device, every model (factory, checkpoint, the env it was
trained on), the simulator stack against the task set's frame digests, and the
release-gate baseline's identity. Each failure is a ``PreflightError`` naming
the option or file and what is allowed; the plugin turns it into a usage error
(exit status 4).
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

from .settings import RunSettings

if TYPE_CHECKING:
    import pytest

    from .tasks import Task, TaskSet
    from .wm import WorldModel


class PreflightError(ValueError):
    """A run that cannot give trustworthy numbers, found before it starts."""


def report_folder(path: Path) -> None:
    """``--wm-report`` must be a folder this process can write (created if missing)."""
    if path.exists() and not path.is_dir():
        raise PreflightError(
            f"--wm-report {path}: exists and is not a folder; name a folder for report.json, report.md and report.html"
        )
    if path.is_dir():
        here = Path.cwd().resolve()
        if path.resolve() == here or path.resolve() in here.parents:
            raise PreflightError(
                f"--wm-report {path}: is the folder pytest runs in (or holds it); reports are swapped "
                "in as a whole folder, so name a folder of their own, e.g. --wm-report report"
            )
        folders = sorted(p.name for p in path.iterdir() if p.is_dir())
        if folders:
            raise PreflightError(
                f"--wm-report {path}: holds folders ({', '.join(folders[:3])}); reports are swapped in "
                "as a whole folder, so name a folder of their own"
            )
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path, prefix=".wmrobust-probe-"):
            pass
        with tempfile.NamedTemporaryFile(dir=path.parent, prefix=f".{path.name}.probe-"):
            pass  # the report is written beside the folder, then renamed into place
    except OSError as err:
        raise PreflightError(f"--wm-report {path}: cannot write there ({err.strerror or err})") from None


def task_numbers(settings: RunSettings, size: int) -> None:
    """``--wm-tasks`` within the task set: a count no larger than it, numbers inside it."""
    pick = settings.tasks
    if isinstance(pick, tuple):
        bad = [i for i in pick if i >= size]
        if bad:
            raise PreflightError(
                f"--wm-tasks: task number(s) {bad} out of range; the {settings.env} set has 0..{size - 1}"
            )
    elif pick is not None and pick > size:
        raise PreflightError(f"--wm-tasks {pick}: the {settings.env} set has {size} tasks; give at most {size}")


def device(spec: str) -> None:
    """``--wm-device`` names a device this process can see."""
    import torch

    kind, _, index = spec.partition(":")
    if kind == "cuda":
        count = torch.cuda.device_count()
        if count == 0:
            raise PreflightError(
                f"--wm-device {spec}: no CUDA GPU is visible to this process (torch "
                f"{torch.__version__}); use --wm-device cpu"
            )
        if index.isdigit() and int(index) >= count:
            raise PreflightError(f"--wm-device {spec}: this process sees {count} CUDA GPU(s), cuda:0..cuda:{count - 1}")
    elif kind == "mps" and not torch.backends.mps.is_available():
        raise PreflightError(f"--wm-device {spec}: MPS is not available here; use --wm-device cpu")


def models(settings: RunSettings) -> dict[str, tuple[WorldModel, str]]:
    """Load every model of the run once (on the CPU), so a bad factory, checkpoint, precision or planner fails now;
    returns each spec's model and resolved precision (``precision.resolve``: what its sessions will record)."""
    from .planning import PROFILES, make_planner
    from .precision import resolve
    from .wm import CheckpointError, load_model

    loaded = {}
    for spec in settings.models:
        try:
            model = load_model(spec, settings.env, settings.checkpoint, "cpu")
            loaded[spec] = model, resolve(settings.precision, model, settings.device)
            make_planner(settings.planner, model, PROFILES[settings.profile])  # a bad planner fails now too
        except (CheckpointError, ValueError) as err:
            raise PreflightError(str(err)) from None
    return loaded


def recorded(settings: RunSettings, loaded: dict[str, tuple[WorldModel, str]]) -> tuple[int, str]:
    """``--wm-episodes``: every episode readable and in the action space of each model (``loaded`` by ``models``),
    at least one start point, and ``--wm-tasks`` among them; returns how many start points the run measures and
    the recorded set's version."""
    from . import recordings
    from .tasks import pick

    assert settings.episodes is not None
    if settings.suite == "cube":
        raise PreflightError(
            "--suite=cube runs on the tasks each model solves in closed loop; recorded episodes (--wm-episodes) "
            "have no closed loop: use --suite=sensing (or fuzz, frontier, recovery, calibrate) on them"
        )
    try:
        found = recordings.load_folder(settings.episodes)
        count = 0
        for spec, (model, _) in loaded.items():
            recordings.check_actions(found, model.env_action_dim, spec)
            points = recordings.starts(
                found, model.history, model.frameskip, settings.episode_stride, settings.goal_offset
            )
            count = max(count, len(points))
    except recordings.EpisodeError as err:
        raise PreflightError(str(err)) from None
    choice = settings.tasks
    if (isinstance(choice, tuple) and max(choice) >= count) or (isinstance(choice, int) and choice > count):
        raise PreflightError(
            f"--wm-tasks {choice}: the recorded episodes give {count} start points (0..{count - 1}; "
            f"--wm-episode-stride {settings.episode_stride})"
        )
    return len(pick(range(count), choice)), recordings.version(found)


def simulator(settings: RunSettings, taskset: TaskSet, tasks: list[Task]) -> dict | None:
    """Render the run's start frames (``--wm-render``) and compare them with the task set's digests of that render.

    ``None`` when every frame matches; with ``--wm-allow-drift`` the drift record the report keeps (and the
    gate refuses); otherwise ``PreflightError`` naming both stacks and the ways forward.
    """
    from . import envs, stack
    from .tasks import TaskSetError, frame_sha

    run_stack = stack.simulator(settings.render)
    try:
        expected, built_stack = _start_digests(settings.render, taskset, tasks)
    except TaskSetError as err:  # no digests of this render for these tasks: nothing to check against
        if settings.allow_drift:
            return {
                "summary": f"start frames not checked: {err}",
                "tasks": [],
                "taskset_stack": None,
                "run_stack": run_stack,
            }
        raise PreflightError(
            f"--wm-render {settings.render}: {err}; or pass --wm-allow-drift to run unchecked "
            "(recorded in the report, which the release gate then refuses)"
        ) from None
    env = envs.make(settings.env, envs.RENDERS[settings.render])
    try:
        differ = [t.id for t in tasks if frame_sha(env.reset_to(t.start_state)) != expected[t.id]]
    finally:
        env.close()
    if not differ:
        return None
    built, here = stack.describe(built_stack), stack.describe(run_stack)
    made = "task set built" if settings.render == "fast" else f"{settings.render} digests made"
    summary = (
        f"{len(differ)} of {len(tasks)} start frames render differently (first: {differ[0]}); {made} "
        f"with {built}; this install has {here}"
    )
    if settings.allow_drift:
        return {"summary": summary, "tasks": differ, "taskset_stack": built_stack, "run_stack": run_stack}
    if settings.render == "fast":
        where, rebuild = (
            f"{settings.env} task set",
            (
                "rebuild the task set on this one (python -m pytest_wmrobust.tasks "
                f"build --env {settings.env} --out FILE)"
            ),
        )
    else:
        from .frame_digests import build_command

        where = f"{settings.env} task set, --wm-render {settings.render}"
        rebuild = (
            f"rebuild its {settings.render} frame digests on this one ({build_command(settings.env, settings.render)})"
        )
    raise PreflightError(
        f"{where}: {summary}. Its replays and every committed number assume the stack it was built "
        f"with: install that stack (scripts/setup installs requirements.lock), or {rebuild}, or pass --wm-allow-drift "
        "to run anyway (recorded in the report, which the release gate then refuses)"
    )


def _start_digests(render: str, taskset: TaskSet, tasks: list[Task]) -> tuple[dict[str, str], dict]:
    """The stored start-frame digest of each run task in ``render`` and the stack that made them; ``TaskSetError``."""
    if render == "fast":  # the task set's own digests
        return {t.id: t.start_frame_sha for t in tasks}, taskset.simulator
    from . import frame_digests
    from .tasks import TaskSetError

    digests = frame_digests.load(taskset, render)
    missing = [t.id for t in tasks if t.id not in digests.start]
    if missing:
        raise TaskSetError(
            f"{taskset.env} task set: its {render} frame digests lack {len(missing)} of the run's tasks "
            f"(first: {missing[0]}); rebuild them with "
            f"{frame_digests.build_command(taskset.env, render)}"
        )
    return digests.start, digests.simulator


def baseline_identity(settings: RunSettings, taskset_version: str, numerics: dict, baseline: dict) -> None:
    """The gate's identity check (``gate.mismatches``) on what is known before planning; the rest is checked after."""
    from .gate import mismatches
    from .planning import PROFILES

    tasks = list(settings.tasks) if isinstance(settings.tasks, tuple) else settings.tasks  # as JSON holds it
    known = {
        "env": settings.env,
        "seed": settings.seed,
        **({"planner": PROFILES[settings.profile].to_dict()} if settings.planner == "cem" else {}),
        "taskset": {"version": taskset_version, "tasks": tasks},
        "numerics": numerics,
    }
    differ = mismatches(known, baseline, short=_short)
    if differ and not settings.compare_force:
        raise PreflightError(
            f"--wm-compare {settings.compare}: the baseline ran other settings ({'; '.join(differ)}); "
            "rerun with the same ones, or pass --wm-compare-force"
        )


def _short(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 160 else text[:157] + "..."


def is_controller(config: pytest.Config) -> bool:
    """True in the process that reports: the xdist controller, or a run without xdist."""
    return not hasattr(config, "workerinput")  # (not the PYTEST_XDIST_WORKER variable: subprocesses inherit it)
