"""Severity table and breaking-point bisection on synthetic stage responses (the search logic alone)."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pytest_wmrobust import degradations, frontier
from pytest_wmrobust.checks import StageCheck
from pytest_wmrobust.severity import SEVERITIES, Severity


def test_every_condition_has_a_valid_severity_from_identity_to_severe():
    assert set(SEVERITIES) == set(degradations.CONDITIONS)
    for sev in SEVERITIES.values():
        degradations.make(sev.condition, **sev.params(0.0))  # valid at both ends
        degradations.make(sev.condition, **sev.params(1.0))
        neutral = next(p.neutral for p in degradations.specs(sev.condition) if p.name == sev.param)
        # occlusion's identity is p = 0; its swept size starts from a single pixel instead
        assert sev.value(0.0) == (1 if sev.condition == "transient_occlusion" else neutral), sev
        assert 0.0 <= sev.reference <= 1.0, sev


def test_the_directional_range_ends_where_half_the_frame_is_blank():
    """DIR ranges (``monotone_until``): a 158 px occluder (half of 224 x 224), gain 0.01, factor 6, none for the
    delays; the rest over their whole range."""
    until = {name: sev.value(sev.monotone_until) for name, sev in SEVERITIES.items() if sev.monotone_until < 1}
    assert until == {
        "transient_occlusion": 158,
        "low_light": pytest.approx(0.01),
        "overexposure": pytest.approx(6.0),
        "delay_5": 0,  # not expected at all: a delay's shift follows the recorded motion
        "delay_10": 0,
    }
    for sev in SEVERITIES.values():
        if sev.monotone_until > 0:
            assert sev.reference <= sev.monotone_until, f"{sev.condition}: the paper's setting is outside its range"


def test_severity_rounds_to_the_parameter_grid_and_rejects_out_of_range():
    blur = SEVERITIES["motion_blur"]
    assert blur.value(0.5) % 2 == 1 and blur.value(0.5) == 33
    assert isinstance(SEVERITIES["delay_5"].value(0.37), int)
    with pytest.raises(ValueError, match=r"severity 1.5 is out of range; valid: numbers in \[0, 1\]"):
        blur.value(1.5)


def step_response(severity: Severity, breaks_at: float):
    """Every stage fails from parameter severity ``breaks_at`` on; counts evaluations."""
    calls = []

    def evaluate(params):
        calls.append(params)
        s = severity.of(params)
        return {stage: StageCheck(stage, "m", s, breaks_at, "below") for stage in ("representation", "prediction")}

    return evaluate, calls


@settings(max_examples=60, deadline=None)
@given(breaks_at=st.floats(0.01, 0.99), steps=st.integers(1, 8))
def test_bisection_brackets_the_breaking_point_within_its_precision(breaks_at, steps):
    sev = SEVERITIES["low_light"]
    evaluate, calls = step_response(sev, breaks_at)
    found = frontier.search(sev, evaluate, steps)
    for f in found.values():
        assert sev.of({"gain": f.last_pass_value}) < breaks_at <= sev.of({"gain": f.breaking_value})
        assert f.breaking_severity - sev.of({"gain": f.last_pass_value}) <= 2.0**-steps + 1e-12
        assert f.precision == pytest.approx(abs(f.breaking_value - f.last_pass_value) / 2)
    assert len(calls) <= steps + 3  # identity, most severe, the paper's setting, then one per step (shared by stages)


def test_integer_parameters_stop_at_neighbouring_values():
    sev = SEVERITIES["delay_5"]
    evaluate, _ = step_response(sev, 7 / 30)
    found = frontier.search(sev, evaluate, steps=10)["representation"]
    assert (found.last_pass_value, found.breaking_value) == (6, 7) and found.precision == 0.5


def test_ends_of_the_range_are_reported_as_such():
    sev = SEVERITIES["frame_loss"]
    never = frontier.search(sev, lambda p: {"planning": StageCheck("planning", "m", 0.0, 1.0, "below")})["planning"]
    assert never.breaking_value is None and never.beyond_reference and "whole range" in never.describe()
    always = frontier.search(sev, lambda p: {"planning": StageCheck("planning", "m", 1.0, 1.0, "below")})["planning"]
    assert always.breaking_value == 0.0 and always.last_pass_value is None and not always.beyond_reference
    assert "fails already at the identity" in always.describe()


def test_sweep_and_bisection_agree_on_a_step():
    sev = SEVERITIES["water_drop"]
    evaluate, _ = step_response(sev, 0.4)
    first_fail = next(s for s, checks in frontier.sweep(sev, evaluate, 65) if not checks["representation"].passed)
    found = frontier.search(sev, evaluate, steps=6)["representation"]
    assert abs(found.breaking_severity - first_fail) <= 2.0**-6


def test_the_figure_is_a_png():
    sev = SEVERITIES["low_light"]
    png = frontier.figure(frontier.search(sev, step_response(sev, 0.5)[0], 3))
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


def test_bisection_steps_must_be_positive():
    with pytest.raises(ValueError, match="bisection steps must be a positive integer, got 0"):
        frontier.search(SEVERITIES["low_light"], lambda p: {}, steps=0)
