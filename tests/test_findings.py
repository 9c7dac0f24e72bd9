"""The findings page: every decidable paper finding with both sets of numbers, including the ones that do not hold."""

import copy
import json
from pathlib import Path

import pytest

from pytest_wmrobust import findings

FULL = Path(__file__).resolve().parents[1] / "docs" / "full-report" / "report.json"


@pytest.fixture(scope="module")
def report():
    return json.loads(FULL.read_text())


def test_the_shipped_run_decides_every_finding_it_measures(report):
    found = findings.claims(report)
    assert len(found) == 20 and all(c.paper and c.here for c in found)
    assert found[-1].holds is None and "recovery" in found[-1].claim  # a sensing run has no recovery pairs
    undecided = [c for c in found if c.holds is None]
    assert all(c.here.startswith(("not measured", "not in this report")) for c in undecided)  # said, never guessed
    held = sum(c.holds is True for c in found)
    assert (
        f"**{held} of 20 paper findings hold** ({20 - len(undecided) - held} do not hold, {len(undecided)} not "
        "measured)"
    ) in findings.markdown(report, "x")


def test_every_finding_is_decided_on_a_current_report():
    current = json.loads((FULL.parent.parent / "example-report" / "report.json").read_text())
    found = findings.claims(current)
    assert [c.holds is None for c in found] == [False] * 19 + [True]


def test_a_finding_that_fails_is_said_plainly(report):
    worse = copy.deepcopy(report)
    worse["conditions"]["delay_5"]["stages"]["internal"]["residual"] = 9.0  # delay_5 now persists further
    claim = next(c for c in findings.claims(worse) if c.claim.startswith("Delay-10 exceeds Delay-5"))
    assert claim.holds is False and "D5/Dcontext 9 -> " in claim.here
    assert (
        "| Delay-10 exceeds Delay-5 at every internal stage. | Stage 2 0.326 -> 0.705; median rank 32 -> 89.5 |"
        in findings.markdown(worse, "x")
    )
    assert "**does not hold**" in findings.markdown(worse, "x")


def test_an_interval_excluding_zero_breaks_the_all_intervals_finding(report):
    worse = copy.deepcopy(report)
    worse["conditions"]["low_light"]["stages"]["outcome"].update(ci_low=-0.4, ci_high=-0.1)
    claim = next(c for c in findings.claims(worse) if c.claim.startswith("All paired 95% intervals"))
    assert claim.holds is False and "not: low_light" in claim.here


def test_a_subset_report_says_what_it_cannot_decide(report):
    part = copy.deepcopy(report)
    part["conditions"] = {k: v for k, v in part["conditions"].items() if k in ("delay_5", "delay_10")}
    found = findings.claims(part)
    missing = [c for c in found if c.here.startswith("not in this report")]
    assert missing and all(c.holds is None for c in missing)


def test_bad_report_file_is_a_clear_error(tmp_path):
    bad = tmp_path / "r.json"
    bad.write_text('{"schema": "other"}')
    with pytest.raises(SystemExit, match="not a pytest-wmrobust report"):
        findings.main([str(bad)])


def test_cube_section_decides_the_table2_findings_and_sets_the_numbers_side_by_side():
    cube = json.loads((FULL.parent.parent / "cube-report" / "report.json").read_text())
    found = findings.cube_claims(cube)
    assert len(found) == 4 and all(c.holds is not None for c in found)
    text = findings.cube_markdown(cube, "cube.json")
    assert "## Cube: DINO-WM and LeWM" in text and "| dinowm | low_light | 2.46 / " in text
    assert "| lewm | delay_10 | 3.95 / " in text and "paper findings hold" in text
