"""Temporal exposure, outcome transitions and the recovery counterfactual: the bookkeeping on known inputs,
and the recovery suite through a real pytest run on the shipped model."""

import json

import numpy as np
import pytest

from pytest_wmrobust import recovery, stages
from pytest_wmrobust.closed_loop import Episode
from pytest_wmrobust.sensing import Window


def episode(success, error_mm=10.0, exposed=False, latest=False):
    exposure = {
        "kind": "stale",
        "calls": 2,
        "calls_exposed": int(exposed) * 2,
        "calls_latest": int(latest),
        "exposed": exposed,
        "latest_exposed": latest,
        "first_call_exposed": exposed,
    }
    return Episode("t", "c", success, None, error_mm, 50, 2, exposure=exposure)


def test_exposure_counts_tasks_and_scores_the_exposed_subset():
    clean = [episode(True), episode(True), episode(False), episode(True)]
    degraded = [episode(False, exposed=True, latest=True), episode(True, exposed=True), episode(True), episode(True)]
    e = stages.exposure(clean, degraded)
    assert (e["tasks_exposed"], e["tasks_latest_exposed"], e["n"]) == (2, 1, 4)
    assert e["exposed_subset"] == {"n": 2, "clean_successes": 2, "degraded_successes": 1}
    assert (e["calls"], e["calls_exposed"], e["calls_latest"]) == (8, 4, 1)


def row(clean_ok, deg_ok, clean_mm, deg_mm, first_clean=True):
    return {
        "clean": {"success": clean_ok, "terminal_error_mm": clean_mm},
        "degraded": {"success": deg_ok, "terminal_error_mm": deg_mm},
        "first_window_clean": first_clean,
    }


def test_transitions_count_flips_large_errors_and_their_overlap_per_family():
    visual, temporal = {"family": "visual"}, {"family": "temporal"}  # each result names its family
    conditions = {
        "low_light": {
            "condition": visual,
            "per_task": [row(True, False, 10, 90), row(True, False, 10, 30), row(False, True, 80, 5)],
        },
        "transient_occlusion": {
            "condition": visual,
            "per_task": [row(True, False, 10, 60, first_clean=True), row(True, True, 10, 10, False)],
        },
        "delay_5": {"condition": temporal, "per_task": [row(True, True, 10, 70)]},
    }
    t = stages.transitions(conditions)
    v = t["visual"]
    assert (v["pairs"], v["clean_successes"], v["down_flips"], v["up_flips"]) == (5, 4, 3, 1)
    assert (v["large_error_increases_among_clean_successes"], v["down_flips_with_large_error"]) == (2, 2)
    assert v["transient_occlusion"] == {
        "down_flips_first_plan_clean": 1,
        "down_flips_first_plan_occluded": 0,
        "first_plan_clean": 1,
    }
    assert t["temporal"]["large_error_increases_among_clean_successes"] == 1 and t["temporal"]["down_flips"] == 0


def test_restoring_the_latest_entry_changes_only_that_entry():
    frames = np.zeros((3, 4, 4, 3), np.uint8)
    degraded = Window(frames, np.zeros((3, 2), np.float32), 30, (15, 20, 25), (20, 25, 30))
    clean = Window(np.full((3, 4, 4, 3), 7, np.uint8), np.ones((3, 2), np.float32), 30, (20, 25, 30), (20, 25, 30))
    restored = recovery.restore_latest(degraded, clean)
    assert restored.indices == (15, 20, 30) and restored.corrupted == (True, True, False)
    assert (restored.frames[:2] == 0).all() and (restored.frames[2] == 7).all() and (degraded.frames == 0).all()
    assert restored.proprio[2].tolist() == [1.0, 1.0] and restored.proprio[0].tolist() == [0.0, 0.0]


def test_recovery_summary_counts_only_pairs_whose_plan_moved():
    pairs = [
        {
            "counts": True,
            "first_degraded": 2.0,
            "first_restored": 1.0,
            "sequence_degraded": 4.0,
            "sequence_restored": 1.0,
            "toward_clean": True,
        },
        {
            "counts": True,
            "first_degraded": 1.0,
            "first_restored": 1.5,
            "sequence_degraded": 2.0,
            "sequence_restored": 3.0,
            "toward_clean": False,
        },
        {
            "counts": False,
            "first_degraded": 0.0,
            "first_restored": 0.0,
            "sequence_degraded": 0.0,
            "sequence_restored": 0.0,
            "toward_clean": False,
        },
    ]
    s = recovery.summarise(pairs)
    assert (s["pairs"], s["tasks"], s["toward_clean"], s["toward_clean_fraction"]) == (2, 3, 1, 0.5)
    assert s["median_decrease_first_action"] == pytest.approx((0.5 - 0.5) / 2)
    assert s["median_decrease_sequence"] == pytest.approx((0.75 - 0.5) / 2)


@pytest.mark.slow
def test_recovery_suite_reports_pairs_and_medians(pytester, run_follows_report):
    result = pytester.runpytest_subprocess(
        "-p",
        "no:cacheprovider",
        "--wm=dinowm",
        "--suite=recovery",
        "--wm-tasks=2",
        "--wm-profile=smoke",
        "--wm-report=out",
    )
    report = json.loads((pytester.path / "out" / "report.json").read_text())
    run_follows_report(result, report)
    result.stdout.fnmatch_lines(
        [
            "*recovery counterfactual (latest entry restored):*",
            "*delay_5: restored plan nearer the clean one in */* pairs (2 tasks)*",
        ]
    )
    assert [r["condition"] for r in report["recovery"]] == ["delay_5", "delay_10"]
    for r in report["recovery"]:
        assert len(r["pairs"]) == 2 and all(p["latest_corrupted"] for p in r["pairs"])  # a delay always stales it
    assert "## Recovery counterfactual" in (pytester.path / "out" / "report.md").read_text()
