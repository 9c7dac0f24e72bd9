"""The findings page: claims decided from a report's numbers, including the ones that do not hold."""

import copy
import json
from pathlib import Path

import pytest

from pytest_wmrobust import findings

FULL = Path(__file__).resolve().parents[1] / "docs" / "full-report" / "report.json"


@pytest.fixture(scope="module")
def report():
    return json.loads(FULL.read_text())


def test_the_shipped_run_decides_every_claim(report):
    found = findings.claims(report)
    assert len(found) == 5 and all(c.holds is not None for c in found)
    assert "delay_10 exceeds delay_5" in findings.markdown(report, "x")


def test_a_claim_that_fails_is_said_plainly(report):
    worse = copy.deepcopy(report)
    worse["conditions"]["delay_5"]["stages"]["internal"]["residual"] = 9.0  # delay_5 now persists further
    claim = next(c for c in findings.claims(worse) if c.claim.startswith("delay_10 exceeds"))
    assert claim.holds is False and "D5/Dcontext 9 -> " in claim.evidence
    assert "| delay_10 exceeds delay_5 at every internal stage. | **no** |" in findings.markdown(worse, "x")


def test_bad_report_file_is_a_clear_error(tmp_path):
    bad = tmp_path / "r.json"
    bad.write_text('{"schema": "other"}')
    with pytest.raises(SystemExit, match="not a pytest-wmrobust report"):
        findings.main([str(bad)])


def test_cube_section_decides_the_table2_claims():
    cube = json.loads((FULL.parent.parent / "cube-report" / "report.json").read_text())
    found = findings.cube_claims(cube)
    assert [c.holds is not None for c in found] == [True, True, True, False]  # the last row is context
    text = findings.cube_markdown(cube, "cube.json")
    assert "## Cube: DINO-WM and LeWM" in text and "clean-solved tasks: DINO-WM 1, LeWM 7 of 50" in text
