"""The noise floor (``--suite=calibrate``): regret, the per-task Stage 3 check, suggested thresholds and the suite.

Units on hand-made scores and floors; the suite itself on the shipped model (smoke planner, two tasks).
"""

import json
import math

import pytest
import torch

from pytest_wmrobust import calibration, checks, stages, thresholds


def test_regret_is_the_chosen_candidates_gap_to_the_best_in_units_of_the_medians():
    scores = torch.tensor([3.0, 1.0, 2.0, 5.0, 4.0])  # best 1, median 3
    assert stages.regret(scores, 1) == 0.0
    assert stages.regret(scores, 0) == pytest.approx(1.0)
    assert stages.regret(scores, 2) == pytest.approx(0.5)
    assert math.isnan(stages.regret(torch.ones(4), 2))  # every candidate ties: no scale to measure against


def test_fuzz_and_frontier_judge_stage3_by_regret_the_sensing_suite_by_same_top():
    values = {"d_repr": 1.0, "residual": 0.1, "same_top_fraction": 0.0, "median_regret": 0.02}
    limits = {"repr_max": 5.0, "residual_max": 0.5, "same_top_min": 0.5, "regret_max": 0.02}
    assert not checks.internal(values, limits.__getitem__)["planning"].passed  # rank 1 lost: same-top fails
    per_task = checks.internal(values, limits.__getitem__, per_task=True)["planning"]
    assert per_task.passed and per_task.rule == "clean_winner_regret <= 0.02"  # at the limit still passes
    assert not checks.internal(values | {"median_regret": 0.021}, limits.__getitem__, per_task=True)["planning"].passed


def _internal(d_repr, residual, regret, same_top=True):
    return stages.InternalStages(d_repr, d_repr, d_repr, d_repr * residual, residual, 1, same_top, regret)


FLOORS = {
    "one_step_older": calibration.internal_floor(
        [_internal(0.1 * i, 0.05 * i, 0.001 * i, same_top=i % 2 == 0) for i in range(1, 21)]
    ),
    "rerendered": calibration.internal_floor([_internal(0.0, math.nan, 0.0)] * 20, identical=20),
    "planner_seed": calibration.outcome_floor([True] * 10 + [False] * 10, [True] * 9 + [False] * 11),
}


def test_suggestions_sit_the_margin_beyond_the_noise_and_say_how():
    s = calibration.suggest(FLOORS, margin=2.0)
    p95 = FLOORS["one_step_older"]["d_repr"]["p95"]  # 1.905
    assert s["repr_max"]["value"] == pytest.approx(3.9)  # 2 x 1.905 = 3.81, rounded up to 2 digits
    assert s["repr_max"]["value"] >= 2 * p95 and f"({p95:.3g})" in s["repr_max"]["derivation"]
    assert s["regret_max"]["value"] >= 2 * FLOORS["one_step_older"]["clean_winner_regret"]["p95"]
    assert s["same_top_min"]["value"] == pytest.approx(0.25)  # half the tasks keep rank 1 under the jitter, / 2
    low = FLOORS["planner_seed"]["ci_low"]
    assert low < 0 and s["dsr_lower_min"]["value"] <= 2 * low


def test_the_suggested_block_is_a_threshold_file_the_plugin_reads(tmp_path):
    s = calibration.suggest(FLOORS, margin=2.0)
    (tmp_path / "pyproject.toml").write_text(calibration.toml_block("dinowm", s, "test"))
    read = thresholds.load(tmp_path)
    for key, suggested in s.items():
        assert read.get(key, "low_light", "dinowm") == pytest.approx(suggested["value"])
        assert read.get(key, "low_light", "lewm") == thresholds.DEFAULTS[key]  # one model's block only


def test_a_threshold_clean_noise_fails_is_judged_failed_on_the_source_nearest_to_it():
    check, source = calibration.judge("representation", FLOORS, {"repr_max": 0.5}.__getitem__)
    assert source == "one_step_older" and not check.passed  # mean d_repr under the jitter is 1.05
    check, _ = calibration.judge("planning_per_task", FLOORS, {"regret_max": 0.0185}.__getitem__)
    assert check.value == pytest.approx(0.1) and not check.passed  # 2 of 20 tasks over: more than 5%
    check, _ = calibration.judge("planning_per_task", FLOORS, {"regret_max": 0.019}.__getitem__)
    assert check.value == pytest.approx(0.05) and check.passed
    check, source = calibration.judge("outcome", FLOORS, {"dsr_lower_min": -0.25}.__getitem__)
    assert source == "planner_seed" and check.value == FLOORS["planner_seed"]["ci_low"]
    with pytest.raises(ValueError, match="unknown calibration stage 'stage5'; allowed: representation"):
        calibration.judge("stage5", FLOORS, {}.__getitem__)


CALIBRATE = ("-p", "no:cacheprovider", "--wm=dinowm", "--suite=calibrate", "--wm-tasks=2", "--wm-profile=smoke")


@pytest.mark.slow
def test_the_calibrate_suite_measures_the_floor_judges_thresholds_and_writes_suggestions(pytester):
    # the smoke planner's own plans are noisy (32 samples): Stages 2-3 only judged in the stricter run below
    loose = "[tool.wmrobust]\nresidual_max = 1000.0\nregret_max = 1000.0\n"
    pytester.makepyprojecttoml(loose)
    result = pytester.runpytest_subprocess(*CALIBRATE, "--wm-report=out", "-n", "0")
    result.assert_outcomes(passed=4, skipped=1)  # Stage 4 on two tasks: undecidable
    report = json.loads((pytester.path / "out" / "report.json").read_text())
    rows = {r["stage"]: r for r in report["calibration"]}
    assert list(rows) == list(calibration.STAGES)
    older = rows["representation"]["floor"]["one_step_older"]
    assert older["n"] == 2 and older["median"] > 0  # one env step of lag moves the latent
    assert rows["representation"]["floor"]["rerendered"]["identical_windows"] == 2  # rendering is bit-exact
    toml = (pytester.path / "out" / "suggested-thresholds.toml").read_text()
    assert "[tool.wmrobust.models.dinowm]" in toml and "# 2 x the 95th percentile of d_repr" in toml
    suggested = rows["representation"]["suggested"]["value"]

    pytester.makepyprojecttoml(loose + f"repr_max = {older['median'] / 2:.6g}\n")
    strict = pytester.runpytest_subprocess(*CALIBRATE, "-n", "2", "--wm-cache=fresh", "--wm-report=strict")
    strict.assert_outcomes(passed=3, failed=1, skipped=1)
    strict.stdout.fnmatch_lines(
        [
            "*representation_shift under noise: one_step_older: d_repr = *, needs d_repr < *; the whole window one env "
            f"step older*suggested repr_max = {suggested:g}*"
        ]
    )
    again = json.loads((pytester.path / "strict" / "report.json").read_text())
    assert {r["stage"]: r["floor"] for r in again["calibration"]} == {s: r["floor"] for s, r in rows.items()}
