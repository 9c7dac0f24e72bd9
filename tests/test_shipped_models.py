"""The embedded default: shipped weights load by name with no network, carry their provenance, and plan."""

import json

import numpy as np
import pytest

from pytest_wmrobust.models.checkpoint import shipped_path
from pytest_wmrobust.wm import load_model


def test_dinowm_scene_drawer_loads_by_name_with_its_provenance():
    model = load_model("dinowm", "scene-drawer")
    assert len(model.digest) == 64 and model.cfg.proprio_dim == 6
    prov = model.provenance
    for key in (
        "data_command",
        "train_commands",
        "encoder_steps",
        "predictor_steps",
        "commit",
        "predictor_val_loss",
        "clean_success",
    ):
        assert key in prov, key
    assert prov["predictor_val_loss"] < prov["predictor_copy_last_baseline"]
    assert shipped_path("dinowm", "scene-drawer").with_suffix(".md").read_text().count(prov["commit"]) == 1
    assert json.dumps(prov)  # plain data


def test_lewm_cube_loads_by_name_with_its_provenance():
    model = load_model("lewm", "cube")
    prov = model.provenance
    for key in ("data_command", "train_commands", "steps", "commit", "val_prediction_loss", "clean_success"):
        assert key in prov, key
    assert prov["val_prediction_loss"] < prov["copy_last_baseline"]
    assert prov["clean_success"]["tasks"] == 50 and prov["clean_success"]["planner"]["iterations"] == 30
    assert shipped_path("lewm", "cube").stat().st_size < 4_000_000
    assert shipped_path("lewm", "cube").with_suffix(".md").read_text().count(prov["commit"]) == 1


@pytest.mark.slow
def test_both_models_compare_on_cube_in_one_run(pytester, run_follows_report):
    """``--wm=dinowm,lewm --suite=cube``: each model on the tasks it solves clean, one Table 2 in the report.

    Cube tasks 28 and 38: in the shipped evaluations (paper planner, fp32) LeWM solves 28 and not 38, DINO-WM 38 and
    not 28. The run is pinned to fp32 like them: in bf16 DINO-WM solves 28 as well (another trajectory).
    """
    result = pytester.runpytest_subprocess(
        "-p",
        "no:cacheprovider",
        "--wm=dinowm,lewm",
        "--wm-precision=fp32",
        "--suite=cube",
        "--wm-tasks=28,38",
        "--wm-conditions=delay_10",
        "--wm-report=out",
        "-n",
        "2",
    )
    report = json.loads((pytester.path / "out" / "report.json").read_text())
    run_follows_report(result, report)
    assert set(report["models"]) == {"dinowm", "lewm"} and report["env"] == "cube"
    assert list(report["conditions"]) == ["dinowm/delay_10", "lewm/delay_10"]
    solved = {key: [row["task"] for row in res["per_task"]] for key, res in report["conditions"].items()}
    assert solved == {"dinowm/delay_10": ["cube-038"], "lewm/delay_10": ["cube-028"]}  # per-model denominators
    for res in report["conditions"].values():
        assert res["clean_solved_only"] and all(row["clean"]["success"] for row in res["per_task"])
    result.stdout.fnmatch_lines(["*by model (the paper's Table 2 layout*", "*dinowm*delay_10*", "*lewm*delay_10*"])


@pytest.mark.slow
def test_shipped_dinowm_runs_the_sensing_suite_on_a_task(pytester, run_follows_report):
    result = pytester.runpytest_subprocess(
        "-p",
        "no:cacheprovider",
        "--wm=dinowm",
        "--suite=sensing",
        "--wm-tasks=1",
        "--wm-conditions=delay_5",
        "--wm-profile=cpu",
        "--wm-report=out",
    )
    report = json.loads((pytester.path / "out" / "report.json").read_text())
    run_follows_report(result, report)
    assert report["model"]["digest"] == load_model("dinowm", "scene-drawer").digest
    assert report["planner"]["iterations"] == 10 and np.isfinite(
        report["conditions"]["delay_5"]["stages"]["internal"]["residual"]
    )
