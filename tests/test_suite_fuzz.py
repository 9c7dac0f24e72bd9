"""The fuzz and frontier suites on the shipped model: failures shrink to their boundary, bisection matches a
dense sweep, and the quick profile repeats exactly with and without xdist.

Thresholds are set so that only Stage 1 of low_light can fail (``repr_max`` 0.25,
the others, the per-task Stage 3 regret included, unreachable); one task and the smoke planner keep runs short.
"""

import json

import pytest

from pytest_wmrobust import checks, frontier
from pytest_wmrobust.session import WmSession
from pytest_wmrobust.settings import RunSettings
from pytest_wmrobust.severity import SEVERITIES

pytestmark = pytest.mark.slow

THRESHOLDS = """
[tool.wmrobust]
residual_max = 1000.0
same_top_min = 0.0
regret_max = 1000.0
[tool.wmrobust.conditions.low_light]
repr_max = 0.25
"""


def run(pytester, suite, report, *extra):
    pytester.makepyprojecttoml(THRESHOLDS)
    result = pytester.runpytest_subprocess(
        "-p",
        "no:cacheprovider",
        "--wm=dinowm",
        f"--suite={suite}",
        "--wm-tasks=1",
        "--wm-conditions=low_light",
        "--wm-profile=smoke",
        f"--wm-report={report}",
        *extra,
    )
    return result, json.loads((pytester.path / report / "report.json").read_text())


def test_a_failing_threshold_shrinks_to_the_bisected_boundary_and_repeats_under_xdist(pytester):
    result, serial = run(pytester, "fuzz", "serial", "-n", "0", "-k", "drawn")
    result.assert_outcomes(failed=1)
    result.stdout.fnmatch_lines(
        [
            "*low_light(gain=*) on scene-drawer-000: representation d_repr = * (needs d_repr < 0.25)*",
            '*examples = [[]{condition = "low_light", task = 0, gain = *}[]]*',
        ]
    )
    (found,) = serial["fuzz"]
    shrunk = found["params"]["gain"]
    assert found["failed"]["representation"]["value"] >= 0.25

    _, bisected = run(pytester, "frontier", "frontier", "-n", "0", "--wm-frontier-steps=6")
    (point,) = [f for f in bisected["frontier"] if f["stage"] == "representation"]
    # the shrunk gain fails, so it lies at or below the boundary, and shrinking went most of the way up to it
    assert point["breaking_value"] - 0.05 <= shrunk <= point["last_pass_value"]
    assert (pytester.path / "frontier" / "frontier-low_light.png").read_bytes()[:4] == b"\x89PNG"

    _, parallel = run(pytester, "fuzz", "parallel", "-n", "2", "-k", "drawn")

    def strip(report):
        return [{k: v for k, v in f.items() if k != "test"} for f in report["fuzz"]]

    assert strip(parallel) == strip(serial)


def test_kept_examples_rerun_and_fail_as_given(pytester):
    pytester.makepyprojecttoml(
        THRESHOLDS + '[tool.wmrobust.fuzz]\nexamples = [{condition = "low_light", task = 0, '
        'gain = 0.05}, {condition = "low_light", task = 0, gain = 0.95}]\n'
    )
    result = pytester.runpytest_subprocess(
        "-p", "no:cacheprovider", "--wm=dinowm", "--suite=fuzz", "--wm-tasks=1", "--wm-profile=smoke", "-k", "kept"
    )
    result.assert_outcomes(passed=1, failed=1)
    result.stdout.fnmatch_lines(["*test_kept_example?low_light-task0-gain=0.05? - AssertionError*"])


def test_bad_kept_example_is_a_clear_usage_error(pytester):
    pytester.makepyprojecttoml('[tool.wmrobust.fuzz]\nexamples = [{condition = "low_light", task = 0, gain = 3.0}]\n')
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "--wm=dinowm", "--suite=fuzz")
    assert result.ret == pytest.ExitCode.USAGE_ERROR
    result.stderr.fnmatch_lines(
        ["*tool.wmrobust.fuzz.examples[[]0[]]: low_light: parameter 'gain'=3.0 is out of range*"]
    )


def test_bisection_agrees_with_a_dense_sweep_on_the_shipped_model(tmp_path):
    session = WmSession(RunSettings(wm="dinowm", suite=None, seed=0, tasks=2, profile="smoke"), tmp_path)
    sev, tau = SEVERITIES["low_light"], 0.3

    def evaluate(params):
        shift = max(session.probe.representation("low_light", params, i) for i in range(2))
        return {"representation": checks.representation(shift, tau)}

    steps = 5
    found = frontier.search(sev, evaluate, steps)["representation"]
    sweep = frontier.sweep(sev, evaluate, 2**steps + 1)
    first_fail = next(s for s, judged in sweep if not judged["representation"].passed)
    assert found.breaking_severity is not None
    assert abs(found.breaking_severity - first_fail) <= 2.0**-steps + 1e-9


def test_the_search_budget_counts_what_a_search_asks_for_not_what_this_process_has_not_seen():
    """Where a search stops cannot depend on what an earlier test in the same worker left in the memo."""
    from pytest_wmrobust.probe import BudgetExhausted, Probe

    probe = Probe(session=None)  # type: ignore[arg-type]  # no evaluation happens below: memo hits and a refusal
    seen = object()
    probe._internal[("low_light", (("gain", 0.5),), 0)] = seen  # as if another test had evaluated it
    probe.allow(1)
    assert probe.internal("low_light", {"gain": 0.5}, 0) is seen  # a memo hit still spends the budget
    assert probe.internal("low_light", {"gain": 0.5}, 0) is seen  # asking again for the same setting does not
    with pytest.raises(BudgetExhausted):
        probe.internal("low_light", {"gain": 0.4}, 0)


def test_a_directional_test_outside_its_expected_range_is_skipped_with_the_reason(pytester):
    result = pytester.runpytest_subprocess(
        "-p", "no:cacheprovider", "--wm=dinowm", "--suite=fuzz", "--wm-tasks=1", "--wm-profile=smoke",
        "--wm-conditions=delay_5,low_light", "-k", "more_severe", "-rs",
    )  # fmt: skip
    result.assert_outcomes(passed=1, skipped=1)  # low_light is drawn within its range; delay_5 has none
    result.stdout.fnmatch_lines(["*SKIPPED*delay_5: more severe need not shift more (its shift follows the recorded*"])
