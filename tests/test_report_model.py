"""The report model is built from plain values (``report.Gathered``): no collector, no pytest run needed."""

from __future__ import annotations

import json
from pathlib import Path

from pytest_wmrobust.report import SCHEMA, Gathered, build_report
from pytest_wmrobust.settings import RunSettings
from pytest_wmrobust.thresholds import Thresholds

EXAMPLE = json.loads((Path(__file__).resolve().parents[1] / "docs" / "example-report" / "report.json").read_text())


def gathered(**changes) -> Gathered:
    """The example report's own results, gathered again."""
    fields = dict(
        settings=RunSettings(wm="dinowm", suite="sensing", seed=0, tasks=5),
        thresholds=Thresholds({}, "shipped defaults"),
        drift=None,
        results={k: EXAMPLE["conditions"][k] for k in reversed(list(EXAMPLE["conditions"]))},  # any arrival order
        checks=list(reversed(EXAMPLE["checks"])),
        frames={},
        findings={},
        runs={"dinowm": {"model_digest": EXAMPLE["model"]["digest"], "planner": EXAMPLE["planner"], "d_step": 1.18}},
        episodes={"clean": {"computed": 5, "reused": 80, "rejected": 0}, "degraded": dict(EXAMPLE["degraded_runs"])},
        interrupted=False,
        gate=None,
    )
    return Gathered(**(fields | changes))


def test_the_report_is_built_from_what_was_gathered_in_table_order():
    report = build_report(gathered())
    assert report["schema"] == SCHEMA and report["model"]["digest"] == EXAMPLE["model"]["digest"]
    assert list(report["conditions"]) == list(EXAMPLE["conditions"])  # Table 1's order, whatever the arrival
    assert [c["test"] for c in report["checks"]] == sorted(c["test"] for c in EXAMPLE["checks"])
    assert report["transitions"]["dinowm"] == EXAMPLE["transitions"]["dinowm"]  # analysis from the same results
    assert report["thresholds"]["values"]["low_light"] == EXAMPLE["thresholds"]["values"]["low_light"]
    assert report["gate"] is None and report["interrupted"] is False


def test_an_interrupted_run_and_a_gate_outcome_are_recorded_as_given():
    gate = {"baseline": "base.json", "error": None, "comparisons": []}
    report = build_report(gathered(interrupted=True, gate=gate, results={}, checks=[]))
    assert report["interrupted"] is True and report["gate"] == gate and report["conditions"] == {}
