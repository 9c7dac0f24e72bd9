"""The pytest11 entry point: declares the ``wmrobust`` options and stays inert without ``--wm``.

Only the standard library and pytest are imported here, so ``pytest --version``
pays nearly nothing for having the plugin installed; numpy, torch and mujoco
load only in runs that name a world model, and only when a test needs them.
"""

from __future__ import annotations

import pytest

from . import options


def pytest_addoption(parser: pytest.Parser) -> None:
    options.add_options(parser)


@pytest.hookimpl(trylast=True)
def pytest_configure(config: pytest.Config) -> None:
    from .settings import SETTINGS, RunSettings

    settings = RunSettings.from_config(config)
    if settings is None:
        return
    from . import fuzz_profiles, thresholds
    from .collector import Collector
    from .fixtures import conditions, frontier, fuzz, run
    from .run_state import RUN, RunState

    try:
        table = thresholds.load(config.rootpath)
    except thresholds.ThresholdError as err:
        raise pytest.UsageError(str(err)) from None
    if isinstance(settings.tasks, tuple):
        _check_task_numbers(settings)
    gate = _gate(settings) if settings.compare is not None else None
    config.stash[SETTINGS] = settings
    config.stash[RUN.state] = RunState(settings, table, gate)
    config.pluginmanager.register(conditions, "wmrobust-conditions")
    config.pluginmanager.register(run, "wmrobust-run")
    config.pluginmanager.register(fuzz, "wmrobust-fuzz")
    config.pluginmanager.register(frontier, "wmrobust-frontier")
    fuzz_profiles.register(settings.fuzz_profile, settings.cache)
    config.pluginmanager.register(Collector(config), "wmrobust-collector")
    # A condition's stage tests share one computation: keep them on one worker (xdist's loadgroup).
    # Workers re-parse the command line, so the controller tells them through workerinput.
    if hasattr(config, "workerinput"):
        if config.workerinput.get("wmrobust_loadgroup"):
            config.option.loadgroup = True
    elif getattr(config.option, "dist", "no") == "load":
        config.option.dist = "loadgroup"
    if settings.suite is not None:
        _collect_suite(config, settings.suite)


def _check_task_numbers(settings) -> None:  # noqa: ANN001 - RunSettings
    """Task numbers past the end of the task set are a usage error now, not an error in every test later."""
    from . import tasks

    n = len(tasks.load(settings.env))
    bad = [i for i in settings.tasks if i >= n]
    if bad:
        raise pytest.UsageError(f"--wm-tasks: task number(s) {bad} out of range; the {settings.env} set has 0..{n - 1}")


def _gate(settings):  # noqa: ANN001, ANN202 - RunSettings -> (baseline report, rules)
    """Read the baseline and rules now, so a bad gate fails before an hour of planning, not after."""
    from . import gate

    try:
        rules = gate.parse_rules(settings.compare_fail or gate.DEFAULT_RULES)
        baseline = gate.load_baseline(settings.compare)
    except gate.GateError as err:
        raise pytest.UsageError(str(err)) from None
    known = {"env": settings.env, "seed": settings.seed, "profile": settings.profile}
    differ = [f"{k}: baseline {baseline.get(k)!r}, this run {v!r}" for k, v in known.items() if baseline.get(k) != v]
    tasks = list(settings.tasks) if isinstance(settings.tasks, tuple) else settings.tasks  # as JSON holds it
    if baseline.get("taskset", {}).get("tasks") != tasks:
        differ.append(f"tasks: baseline {baseline.get('taskset', {}).get('tasks')!r}, this run {settings.tasks!r}")
    if differ and not settings.compare_force:
        raise pytest.UsageError(f"--wm-compare {settings.compare}: the baseline ran other settings ({'; '.join(differ)}); "
                                "rerun with the same ones, or pass --wm-compare-force")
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

    def __init__(self, path):  # noqa: ANN001 - pathlib.Path
        self.path = path

    def pytest_ignore_collect(self, collection_path):  # noqa: ANN001, ANN201
        if collection_path.parent == self.path.parent and collection_path.suffix == ".py":
            return collection_path != self.path
        return None

    def pytest_collect_file(self, file_path, parent):  # noqa: ANN001, ANN201
        if file_path == self.path:
            return pytest.Module.from_parent(parent, path=file_path)
        return None
