"""The ``wmrobust`` option group: every command-line flag, its ini twin and its parser.

One table, read by ``pytest_addoption`` (to declare) and by ``RunSettings``
(to resolve: command line, then ini file, then default). Later options join
the table; nothing else changes.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import pytest

from . import registry
from .precision import PRECISIONS


@dataclass(frozen=True)
class Option:
    """One option: ``--flag``, its ini name, help, default and a parser that raises ``ValueError``."""

    flag: str
    ini: str
    help: str
    parse: Callable[[str], Any]
    default: str | None = None
    metavar: str = "VALUE"
    switch: bool = False  # no value on the command line, a bool in the ini file

    @property
    def dest(self) -> str:
        return self.flag.lstrip("-").replace("-", "_")


def _nonneg_int(label: str) -> Callable[[str], int]:
    def parse(value: str) -> int:
        try:
            number = int(value)
        except ValueError:
            raise ValueError(f"{label} must be a non-negative integer, got {value!r}") from None
        if number < 0:
            raise ValueError(f"{label} must be a non-negative integer, got {value!r}")
        return number

    return parse


def _positive_int(label: str) -> Callable[[str], int]:
    base = _nonneg_int(label)

    def parse(value: str) -> int:
        number = base(value)
        if number == 0:
            raise ValueError(f"{label} must be at least 1, got {value!r}")
        return number

    return parse


def _margin(value: str) -> float:
    try:
        number = float(value)
    except ValueError:
        raise ValueError(f"--wm-calibrate-margin must be a number >= 1, got {value!r}") from None
    if not number >= 1 or number == float("inf"):
        raise ValueError(f"--wm-calibrate-margin must be a finite number >= 1, got {value!r}")
    return number


def _choice(label: str, allowed: tuple[str, ...]) -> Callable[[str], str]:
    def parse(value: str) -> str:
        if value not in allowed:
            raise ValueError(f"unknown {label} {value!r}; allowed: {', '.join(allowed)}")
        return value

    return parse


def _suite(value: str) -> str:
    registry.suite_path(value)
    return value


def _model(value: str) -> str:
    names = [v.strip() for v in value.split(",")]
    for name in names:
        registry.model_factory(name)
    if len(set(names)) != len(names):
        raise ValueError(f"--wm={value}: a model is named twice")
    return ",".join(names)


def _tasks(value: str) -> int | tuple[int, ...]:
    if "," not in value:
        return _positive_int("--wm-tasks")(value)
    picks = tuple(_nonneg_int("--wm-tasks task number")(v.strip()) for v in value.split(",") if v.strip())
    if not picks:
        raise ValueError(f"--wm-tasks {value!r} names no task; give a count N or task numbers I,J")
    if len(set(picks)) != len(picks):
        raise ValueError(f"--wm-tasks {value!r} names a task twice")
    return picks


def _conditions(value: str) -> tuple[str, ...]:
    names = tuple(v.strip() for v in value.split(",") if v.strip())
    unknown = [n for n in names if not registry.is_condition(n)]
    if unknown or not names:
        raise ValueError(
            f"unknown condition(s) {', '.join(map(repr, unknown)) or repr(value)}; "
            f"allowed: {', '.join(registry.conditions())}, 'package.module:ConditionClass', or visual+temporal"
        )
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(f"{value!r} names {', '.join(twice)} more than once")
    return names


def _planner(value: str) -> str:
    if value != "cem" and not registry.is_path(value):
        raise ValueError(f"unknown planner {value!r}; allowed: cem, or 'package.module:factory' for your own")
    return value


def _device(value: str) -> str:
    """``cpu``, ``cuda``, ``cuda:N``, ``cuda:*`` or ``mps``: checked for form here, for presence when the run starts."""
    kind, _, index = value.partition(":")
    if kind not in ("cpu", "cuda", "mps") or (index and not (index.isdigit() or (kind == "cuda" and index == "*"))):
        raise ValueError(
            f"unknown device {value!r}; allowed: cpu, cuda, cuda:N, cuda:* (one GPU per xdist worker), mps"
        )
    return value


def _switch(value: str) -> bool:
    return value.lower() in ("1", "true", "yes", "on")


OPTIONS: tuple[Option, ...] = (
    Option(
        "--wm",
        "wm",
        "world model(s) to test: dinowm, lewm or package.module:factory, comma-separated to compare "
        "several in one run (dinowm,lewm); activates the plugin",
        _model,
        metavar="MODEL",
    ),
    Option("--suite", "wm_suite", "robustness suite to run (a file in the shipped suites/)", _suite, metavar="NAME"),
    Option(
        "--wm-seed",
        "wm_seed",
        "run seed for every random draw (default 0)",
        _nonneg_int("seed"),
        default="0",
        metavar="N",
    ),
    Option(
        "--wm-env",
        "wm_env",
        "environment and task set: scene-drawer or cube (default: cube for --suite=cube, scene-drawer otherwise)",
        _choice("env", registry.ENVS),
        metavar="ENV",
    ),
    Option(
        "--wm-tasks",
        "wm_tasks",
        "use the first N tasks of the fixed task set (with --wm-episodes: of the recorded start points), or the "
        "numbers listed (e.g. 3,7,28); default: all",
        _tasks,
        metavar="N|I,J",
    ),
    Option(
        "--wm-conditions",
        "wm_conditions",
        "comma-separated conditions to run (default: all ten)",
        _conditions,
        metavar="A,B",
    ),
    Option(
        "--wm-profile",
        "wm_profile",
        "planner profile: paper (300x30, default), cpu (300x10) or smoke (plumbing only)",
        _choice("planner profile", ("paper", "cpu", "smoke")),
        default="paper",
        metavar="NAME",
    ),
    Option(
        "--wm-planner",
        "wm_planner",
        "the planner: cem (the paper's CEM, default) or package.module:factory for your own (see planning.Planner)",
        _planner,
        default="cem",
        metavar="NAME",
    ),
    Option(
        "--wm-render",
        "wm_render",
        "how frames are rendered: fast (default; the shipped models and their data) or "
        "ogbench (OGBench's default quality, what upstream models were trained on; ~20x slower per frame)",
        _choice("render", registry.RENDERS),
        default="fast",
        metavar="NAME",
    ),
    Option(
        "--wm-precision",
        "wm_precision",
        "what the model's rollouts compute in: auto (default; bf16 where the CPU has AMX and the model offers it, "
        "else fp32), fp32 or bf16; recorded in the report, cache keys and gate identity",
        _choice("precision", PRECISIONS),
        default="auto",
        metavar="NAME",
    ),
    Option("--wm-checkpoint", "wm_checkpoint", "weights to load instead of the shipped ones", str, metavar="PATH"),
    Option(
        "--wm-device",
        "wm_device",
        "torch device for the model (default cpu); cuda:* gives xdist worker gwN the GPU N (mod the GPU count)",
        _device,
        default="cpu",
        metavar="DEV",
    ),
    Option(
        "--wm-threads",
        "wm_threads",
        "torch threads per process (default 1; xdist workers each get their own)",
        _positive_int("--wm-threads"),
        default="1",
        metavar="N",
    ),
    Option(
        "--wm-fuzz-profile",
        "wm_fuzz_profile",
        "fuzzing effort: quick (CI: derandomized, 6 examples, 15 "
        "evaluations per test, default) or thorough (200 examples, example database in the cache)",
        _choice("fuzz profile", ("quick", "thorough")),
        default="quick",
        metavar="NAME",
    ),
    Option(
        "--wm-frontier-steps",
        "wm_frontier_steps",
        "bisection steps of a breaking-point search: the point is found to 2**-N of the searched range (default 5)",
        _positive_int("--wm-frontier-steps"),
        default="5",
        metavar="N",
    ),
    Option(
        "--wm-calibrate-margin",
        "wm_calibrate_margin",
        "--suite=calibrate: suggested thresholds sit this factor beyond the noise floor (default 2)",
        _margin,
        default="2",
        metavar="M",
    ),
    Option(
        "--wm-episodes",
        "wm_episodes",
        "Stages 1-3 on recorded episodes (a folder of .npz files, see pytest_wmrobust.recordings) instead of the "
        "simulator's tasks; Stage 4 is not measured",
        str,
        metavar="DIR",
    ),
    Option(
        "--wm-episode-stride",
        "wm_episode_stride",
        "with --wm-episodes: steps between start points (default 10)",
        _positive_int("--wm-episode-stride"),
        default="10",
        metavar="K",
    ),
    Option(
        "--wm-goal-offset",
        "wm_goal_offset",
        "with --wm-episodes: the goal of a start point is the recorded frame N steps later (default 20), unless "
        "the episode records a goal_frame",
        _positive_int("--wm-goal-offset"),
        default="20",
        metavar="N",
    ),
    Option("--wm-report", "wm_report", "write report.json, report.md and report.html into DIR", str, metavar="DIR"),
    Option(
        "--wm-cache",
        "wm_cache",
        "cache folder for clean runs (default .wmrobust-cache in the rootdir)",
        str,
        metavar="DIR",
    ),
    Option("--wm-compare", "wm_compare", "release gate: compare with this baseline report.json", str, metavar="JSON"),
    Option(
        "--wm-compare-fail",
        "wm_compare_fail",
        "what counts as a regression, e.g. 'residual=0.05,sr_degraded=10%%' "
        "(default residual=0.1,same_top_fraction=0.1,sr_degraded=0.1)",
        str,
        metavar="RULES",
    ),
    Option(
        "--wm-compare-force",
        "wm_compare_force",
        "compare even when tasks, settings or the simulator stack differ from the baseline's",
        _switch,
        switch=True,
    ),
    Option(
        "--wm-allow-drift",
        "wm_allow_drift",
        "run although this install renders the task set's start frames "
        "differently from when it was built (recorded in the report, which the gate then refuses)",
        _switch,
        switch=True,
    ),
)


def add_options(parser: pytest.Parser) -> None:
    """Declare the group on the command line and in the ini file."""
    group = parser.getgroup("wmrobust", "world-model sensing robustness (pytest-wmrobust)")
    for opt in OPTIONS:
        if opt.switch:
            group.addoption(opt.flag, dest=opt.dest, action="store_const", const="true", default=None, help=opt.help)
        else:
            group.addoption(opt.flag, dest=opt.dest, default=None, metavar=opt.metavar, help=opt.help)
        parser.addini(opt.ini, f"default for {opt.flag}: {opt.help.replace('%%', '%')}", default=opt.default)


def active(config: pytest.Config) -> bool:
    """Whether this run names a world model (``--wm`` or its ini twin): the plugin is inert otherwise."""
    return raw(config, next(o for o in OPTIONS if o.dest == "wm"))[0] is not None


def raw(config: pytest.Config, opt: Option) -> tuple[str | None, str]:
    """The unparsed value of ``opt`` (command line over ini) and where it came from."""
    value = config.getoption(opt.dest)
    if value is not None:
        return str(value).strip(), opt.flag
    value = config.getini(opt.ini)
    return (str(value).strip() or None if value is not None else None), f"ini option {opt.ini!r}"


def resolve(config: pytest.Config) -> dict[str, Any]:
    """Each option's parsed value (command line over ini over default); ``UsageError`` naming a bad one."""
    values: dict[str, Any] = {}
    for opt in OPTIONS:
        value, source = raw(config, opt)
        try:
            values[opt.dest] = None if value is None else opt.parse(value)
        except ValueError as err:
            raise pytest.UsageError(f"{source}: {err}") from None
    return values
