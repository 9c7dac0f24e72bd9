"""Adding a condition and a model from outside: by module path, and as an installed package's entry points."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from pytest_wmrobust import degradations, options, registry

EXTRAS = Path(__file__).parent / "extension"
ENTRY_POINTS = """[pytest_wmrobust.conditions]
invert = wmrobust_extras:Invert

[pytest_wmrobust.models]
smalldino = wmrobust_extras:small_dinowm
"""


def install(site: Path) -> Path:
    """A site folder holding ``wmrobust_extras`` and the metadata of a package that declares its entry points."""
    site.mkdir(exist_ok=True)
    (site / "wmrobust_extras.py").write_text((EXTRAS / "wmrobust_extras.py").read_text())
    info = site / "wmrobust_extras-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: wmrobust-extras\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(ENTRY_POINTS)
    return site


def run_suite(pytester, *args):
    """The sensing suite on one task with the smoke planner, its report in ``out/``: (result, report)."""
    result = pytester.runpytest_subprocess(
        "-p", "no:cacheprovider", "--suite=sensing", "--wm-tasks=1", "--wm-profile=smoke", "--wm-report=out", *args
    )
    return result, json.loads((pytester.path / "out" / "report.json").read_text())


@pytest.fixture
def installed(tmp_path, monkeypatch):
    site = install(tmp_path / "site")
    monkeypatch.syspath_prepend(str(site))
    yield site
    sys.modules.pop("wmrobust_extras", None)
    degradations._EXTRA.clear()


def test_an_installed_condition_and_model_are_known_by_name(installed):
    assert "invert" in registry.conditions() and registry.condition_source("invert") == "wmrobust_extras:Invert"
    assert registry.model_factory("smalldino") == "wmrobust_extras:small_dinowm"
    assert options._conditions("low_light,invert") == ("low_light", "invert")
    cond = degradations.make("invert", amount=0.5)
    assert cond.to_dict() == {"name": "invert", "family": "visual", "params": {"amount": 0.5}}
    frame = np.full((8, 8, 3), 200, np.uint8)
    assert (cond.episode(0, frame.shape).apply(frame, 0) == 128).all()  # round(200 * 0.5 + 55 * 0.5)
    with pytest.raises(
        ValueError, match=r"invert: parameter 'amount'=2.0 is out of range; valid: numbers in \[0.0, 1.0\]"
    ):
        degradations.make("invert", amount=2.0)


def test_a_condition_by_module_path_and_what_is_refused(installed):
    assert degradations.make("wmrobust_extras:Invert").family == "visual"
    with pytest.raises(ValueError, match=r"condition 'wmrobust_extras:small_dinowm': .* not a VisualCondition"):
        degradations.make("wmrobust_extras:small_dinowm")
    with pytest.raises(ValueError, match=r"condition 'nosuch.mod:Thing': cannot load"):
        degradations.make("nosuch.mod:Thing")
    with pytest.raises(ValueError, match=r"unknown condition 'brighten'; allowed: low_light, .*invert"):
        degradations.make("brighten")
    with pytest.raises(ValueError, match=r"unknown condition\(s\) 'brighten'; allowed: .*invert"):
        options._conditions("brighten")


def test_added_and_composed_conditions_get_a_severity_from_their_specs(installed):
    from pytest_wmrobust.severity import SEVERITIES

    assert SEVERITIES["invert"].params(0.25) == {"amount": 0.25}  # neutral 0 -> the far end, 1
    composed = SEVERITIES["invert+delay_5"]
    assert (composed.param, composed.mild, composed.severe) == ("invert.amount", 0.0, 1.0)
    assert SEVERITIES["delay_5"].severe == 30  # the table's own entries stay


def test_a_package_cannot_shadow_a_built_in_name(installed):
    (installed / "wmrobust_extras-1.0.dist-info" / "entry_points.txt").write_text(
        "[pytest_wmrobust.models]\ndinowm = wmrobust_extras:small_dinowm\n"
        "[pytest_wmrobust.conditions]\nlow_light = wmrobust_extras:Invert\n"
    )
    assert registry.model_factory("dinowm") == registry.BUILTIN_MODELS["dinowm"]
    assert type(degradations.make("low_light")).__name__ == "LowLight"


@pytest.mark.slow
def test_the_sensing_suite_runs_an_installed_model_on_an_installed_condition(
    pytester, monkeypatch, checkpoint, run_follows_report
):
    site = install(pytester.path / "site")
    monkeypatch.setenv("PYTHONPATH", str(site))
    monkeypatch.setenv("WMROBUST_TEST_CHECKPOINT", str(checkpoint))
    result, report = run_suite(
        pytester, "--wm=smalldino", "--wm-conditions=invert,wmrobust_extras:Invert,invert+delay_5"
    )
    run_follows_report(result, report)
    assert report["model"]["spec"] == "smalldino"
    assert [r["condition"] for r in report["conditions"].values()] == [
        {"name": "invert", "family": "visual", "params": {"amount": 1.0}},
        {"name": "invert+delay_5", "family": "composed", "params": {"invert.amount": 1.0, "delay_5.steps": 5}},
        {"name": "wmrobust_extras:Invert", "family": "visual", "params": {"amount": 1.0}},
    ]
    both = report["conditions"]["invert+delay_5"]["per_task"][0]
    assert both["degraded"]["exposure"]["kind"] == "stale" and both["d_repr"] > 0  # delayed, and inverted
    assert report["conditions"]["invert"]["per_task"][0]["d_repr"] > 0  # the frames were inverted
    assert report["transitions"]["smalldino"]["visual"]["conditions"] == ["invert", "wmrobust_extras:Invert"]


CONFTEST = """
import json
from pathlib import Path

import wmrobust_extras

SEEN = []


def pytest_wmrobust_add_conditions(config):
    return {"negative": wmrobust_extras.Invert}


def pytest_wmrobust_add_models(config):
    return {"mydino": wmrobust_extras.small_dinowm}


def pytest_wmrobust_condition_result(config, key, result):
    SEEN.append(key)
    Path("seen.json").write_text(json.dumps(SEEN))


def pytest_wmrobust_report(config, report):
    return {"my_summary": {"conditions": sorted(report["conditions"]), "seen": list(SEEN)}}
"""


def test_a_hook_cannot_take_a_built_in_name_or_add_a_non_callable():
    with pytest.raises(ValueError, match=r"name 'low_light' is taken"):
        registry.add("condition", {"low_light": object})
    with pytest.raises(ValueError, match=r"'x' maps to 3, which is not a class/factory"):
        registry.add("model", {"x": 3})


@pytest.mark.slow
def test_a_conftest_adds_a_condition_and_a_model_sees_results_and_adds_to_the_report(
    pytester, monkeypatch, checkpoint, run_follows_report
):
    monkeypatch.setenv("PYTHONPATH", str(EXTRAS))
    monkeypatch.setenv("WMROBUST_TEST_CHECKPOINT", str(checkpoint))
    pytester.makeconftest(CONFTEST)
    result, report = run_suite(pytester, "--wm=mydino", "--wm-conditions=negative", "-n", "2")
    run_follows_report(result, report)
    assert report["model"]["spec"] == "mydino"
    assert report["conditions"]["negative"]["condition"]["family"] == "visual"
    assert json.loads((pytester.path / "seen.json").read_text()) == ["negative"]  # seen once, on the controller
    assert report["extensions"] == {"my_summary": {"conditions": ["negative"], "seen": ["negative"]}}
    assert "## my_summary" in (pytester.path / "out" / "report.md").read_text()


def test_a_planner_by_path_and_what_is_refused(monkeypatch):
    from pytest_wmrobust.planning import PROFILES, Planner, make_planner
    from pytest_wmrobust.wm import load_model

    monkeypatch.syspath_prepend(str(EXTRAS))
    model = load_model("dinowm", "scene-drawer")
    planner = make_planner("wmrobust_extras:RandomShooting", model, PROFILES["smoke"])
    assert isinstance(planner, Planner) and planner.describe()["name"] == "random-shooting"
    assert isinstance(make_planner("cem", model, PROFILES["smoke"]), Planner)
    with pytest.raises(ValueError, match=r"--wm-planner=wmrobust_extras:not_a_planner: the factory returned object"):
        make_planner("wmrobust_extras:not_a_planner", model, PROFILES["smoke"])
    with pytest.raises(ValueError, match=r"unknown planner 'mppi'; allowed: cem, or 'package.module:factory'"):
        options._planner("mppi")


@pytest.mark.slow
def test_the_sensing_suite_runs_a_users_planner(pytester, monkeypatch, checkpoint, run_follows_report):
    monkeypatch.setenv("PYTHONPATH", str(EXTRAS))
    result, report = run_suite(
        pytester,
        "--wm=dinowm",
        f"--wm-checkpoint={checkpoint}",
        "--wm-planner=wmrobust_extras:RandomShooting",
        "--wm-conditions=low_light",
    )
    run_follows_report(result, report)
    assert report["planner"] == {"name": "random-shooting", "samples": 32, "horizon": 5}
    row = report["conditions"]["low_light"]["per_task"][0]
    assert 1 <= row["clean_winner_rank"] <= 32  # Stage 3 ranked the planner's own 32 candidates
