"""The pytest11 entry point: declares the ``wmrobust`` options and stays inert without ``--wm``.

Only the standard library and pytest are imported here, so ``pytest --version``
pays nearly nothing for having the plugin installed; numpy, torch and mujoco
load only in runs that name a world model, and only when a test needs them.
"""

from __future__ import annotations

from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

import pytest

from . import options

if TYPE_CHECKING:  # annotations only: these load in active runs, never at start-up
    from .gate import Rule
    from .run_state import RunState
    from .settings import RunSettings


def pytest_addoption(parser: pytest.Parser) -> None:
    options.add_options(parser)


def pytest_addhooks(pluginmanager: pytest.PytestPluginManager) -> None:
    from . import hookspecs

    pluginmanager.add_hookspecs(hookspecs)


@pytest.hookimpl(trylast=True)
def pytest_configure(config: pytest.Config) -> None:
    from .settings import SETTINGS, RunSettings

    if options.active(config):  # names other plugins add, before the options naming them are checked
        from . import registry

        for added in config.hook.pytest_wmrobust_add_conditions(config=config):
            registry.add("condition", added)
        for added in config.hook.pytest_wmrobust_add_models(config=config):
            registry.add("model", added)
    settings = RunSettings.from_config(config)
    if settings is None:
        return
    from . import fuzz_profiles, thresholds
    from .collector import Collector
    from .fixtures import conditions, frontier, fuzz, wm_fixture
    from .run_state import RUN, RunState

    try:
        table = thresholds.load(Path(config.invocation_params.dir))
    except thresholds.ThresholdError as err:
        raise pytest.UsageError(str(err)) from None
    gate = _gate(settings.compare, settings.compare_fail) if settings.compare is not None else None
    drift, n_tasks = _preflight(config, settings, gate)
    config.stash[SETTINGS] = settings
    config.stash[RUN.state] = state = RunState(settings, table, gate, drift)
    config.pluginmanager.register(conditions, "wmrobust-conditions")
    config.pluginmanager.register(wm_fixture, "wmrobust-wm")
    config.pluginmanager.register(fuzz, "wmrobust-fuzz")
    config.pluginmanager.register(frontier, "wmrobust-frontier")
    fuzz_profiles.register(settings.fuzz_profile, settings.cache_dir)
    _live_progress(config, state, n_tasks)  # after the fuzz profile: it imports the suite module
    config.pluginmanager.register(Collector(config), "wmrobust-collector")
    if settings.suite is not None:
        _collect_suite(config, settings.suite)


def _live_progress(config: pytest.Config, state: RunState, n_tasks: int) -> None:
    """Finished episodes go to a progress board on the reporting process: directly, or from xdist workers by channel."""
    from . import live

    if hasattr(config, "workerinput"):
        if live.ENV_KEY in config.workerinput:
            state.progress = live.Sender(config.workerinput[live.ENV_KEY])
        return
    import importlib

    from . import registry

    settings = state.settings
    suite = importlib.import_module(f"pytest_wmrobust.suites.{settings.suite}") if settings.suite else None
    conditions = settings.conditions or getattr(suite, "CONDITIONS", registry.CONDITIONS)
    recorded = settings.episodes is not None  # recorded episodes: no clean closed loop
    units = getattr(suite, "progress_units", None)  # a suite whose units are not clean + one per condition
    per_task = units(recorded) if units is not None else (0 if recorded else 1) + len(conditions)
    progress = live.LiveProgress(config, len(settings.models) * n_tasks * per_task, n_tasks)
    state.progress = progress.board.update
    config.pluginmanager.register(progress, "wmrobust-live")


def _preflight(
    config: pytest.Config, settings: RunSettings, gate: tuple[dict, list[Rule]] | None
) -> tuple[dict | None, int]:
    """Every start-up check, once, in the reporting process; returns the simulator drift record (or None) and how
    many tasks (or recorded start points) the run measures (0 on a worker, which does not count)."""
    from . import preflight, stack, tasks

    if not preflight.is_controller(config):
        return None, 0
    try:
        if settings.report is not None:
            preflight.report_folder(settings.report)
        taskset = tasks.load(settings.env)
        if settings.episodes is None:
            preflight.task_numbers(settings, len(taskset))
        preflight.device(settings.device)
        loaded = preflight.models(settings)
        if settings.episodes is None:
            run_tasks = tasks.pick(taskset.tasks, settings.tasks)
            drift, n_tasks, version = preflight.simulator(settings, taskset, run_tasks), len(run_tasks), taskset.version
        else:  # recorded episodes: no simulator frames to check
            drift, (n_tasks, version) = None, preflight.recorded(settings, loaded)
        if gate is not None:
            preflight.baseline_identity(
                settings, version, stack.numerics(settings.device, loaded[settings.wm][1], settings.render), gate[0]
            )
    except (preflight.PreflightError, tasks.TaskSetError) as err:
        raise pytest.UsageError(str(err)) from None
    return drift, n_tasks


def _gate(compare: Path, compare_fail: str | None) -> tuple[dict, list[Rule]]:
    """Read the baseline and rules now, so a bad gate fails before an hour of planning, not after."""
    from . import gate

    try:
        rules = gate.parse_rules(compare_fail if compare_fail is not None else gate.DEFAULT_RULES)
        baseline = gate.load_baseline(compare)
    except gate.GateError as err:
        raise pytest.UsageError(str(err)) from None
    return baseline, rules


def _collect_suite(config: pytest.Config, suite: str) -> None:
    """Collect the suite file (from the shipped suites folder, so node ids read ``sensing.py::test_...``).

    Explicit paths on the command line are kept beside it.
    """
    from . import registry

    folder = str(registry.suites_dir())
    if config.args_source != pytest.Config.ArgsSource.ARGS:
        config.args = [folder]
    elif folder not in config.args:
        config.args.append(folder)
    config.pluginmanager.register(_SuiteFiles(registry.suite_path(suite)), "wmrobust-suite")


class _SuiteFiles:
    """Collects exactly the chosen suite file out of the suites folder (whose names are not test_*.py)."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def pytest_ignore_collect(self, collection_path: Path) -> bool | None:
        if collection_path.parent == self.path.parent and collection_path.suffix == ".py":
            return collection_path != self.path
        return None

    @pytest.hookimpl(tryfirst=True)
    def pytest_collect_directory(self, path: Path, parent: pytest.Collector) -> pytest.Dir | None:
        # a plain folder, not a Package: pytest would import its __init__.py as top-level ``suites``
        if path == self.path.parent:
            return pytest.Dir.from_parent(parent, path=path)
        return None

    def pytest_collect_file(self, file_path: Path, parent: pytest.Collector) -> pytest.Module | None:
        if file_path == self.path:
            return _SuiteModule.from_parent(parent, path=file_path)
        return None


class _SuiteModule(pytest.Module):
    """A suite file imported under its one package name, ``pytest_wmrobust.suites.<name>``.

    pytest's own import would name it after the folders above it (``suites.sensing`` in the repo),
    a second module object for one file.
    """

    def _getobj(self) -> ModuleType:
        import importlib

        return importlib.import_module(f"pytest_wmrobust.suites.{self.path.stem}")
