"""Shared settings for the project's own tests, and the check that a suite run did what its report says."""

import os
import re
from pathlib import Path

import pytest
from hypothesis import settings

settings.register_profile("ci", derandomize=True, deadline=None, database=None, max_examples=50)
settings.register_profile("dev", deadline=None, max_examples=50)
settings.load_profile("ci" if os.environ.get("CI") else "dev")


def _test_name(nodeid: str) -> str:
    """``sensing.py::test_x[low_light]`` from a node id, whichever folder pytest counted it from."""
    return nodeid.rsplit("/", 1)[-1]


def _run_follows_report(result: pytest.RunResult, report: dict) -> None:
    """A suite run's exit status and test outcomes are its report's check verdicts.

    Each check in ``report["checks"]`` is one test: a failed check is that test failing, a passed one it passing,
    an undecidable one it skipped; a recovery test with no pair to restore is skipped without a check. The exit
    status is 1 exactly when some check failed, else 0; nothing errors.
    """
    from pytest_wmrobust.report import outcome_of

    verdicts = [outcome_of(c) for c in report["checks"]]
    failed = sorted(_test_name(c["test"]) for c in report["checks"] if outcome_of(c) == "failed")
    shown = sorted(_test_name(n) for n in re.findall(r"^FAILED (\S+)", result.stdout.str(), re.M))
    out = result.stdout.str()[-3000:] + result.stderr.str()[-2000:]
    assert shown == failed, (shown, failed, out)
    counts = result.parseoutcomes()
    no_pairs = sum(r["summary"]["pairs"] == 0 for r in report.get("recovery", []))
    expected = {
        "failed": len(failed),
        "passed": verdicts.count("passed"),
        "skipped": verdicts.count("undecidable") + no_pairs,
        "errors": 0,
    }
    assert {k: counts.get(k, 0) for k in expected} == expected, out
    assert result.ret == (pytest.ExitCode.TESTS_FAILED if failed else pytest.ExitCode.OK), out


@pytest.fixture
def run_follows_report():
    """``run_follows_report(result, report)``: assert a suite run's exit status and outcomes from its report."""
    return _run_follows_report


@pytest.fixture
def suite_run(pytester: pytest.Pytester, checkpoint: Path):
    """``suite_run(*options, tasks="2", conditions="low_light,delay_5")``: the sensing suite on the test checkpoint
    with the smoke planner, in a pytester subprocess (torch and mujoco do not run in-process)."""

    def run(*extra: str, tasks: str = "2", conditions: str = "low_light,delay_5") -> pytest.RunResult:
        return pytester.runpytest_subprocess(
            "-p",
            "no:cacheprovider",
            "--wm=dinowm",
            "--suite=sensing",
            f"--wm-checkpoint={checkpoint}",
            f"--wm-tasks={tasks}",
            f"--wm-conditions={conditions}",
            "--wm-profile=smoke",
            *extra,
        )

    return run


@pytest.fixture(scope="session")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A randomly initialised small DINO-WM checkpoint: the suites' plumbing tests run on it (real model, real
    rendering; its robustness is not the point)."""
    import torch

    from pytest_wmrobust.models.dinowm.architecture import DinoWMConfig
    from pytest_wmrobust.models.dinowm.checkpoint import save_checkpoint
    from pytest_wmrobust.models.dinowm.model import DinoWM

    torch.manual_seed(0)
    return save_checkpoint(
        DinoWM(DinoWMConfig(proprio_dim=6, encoder_depth=1, predictor_depth=1)),
        tmp_path_factory.mktemp("ckpt") / "random.pt",
        {"note": "random weights for plumbing tests"},
    )
