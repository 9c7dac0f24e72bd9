"""--suite=sensing: the ten sensing conditions on scene-drawer, one test per stage and condition.

Each test reads the condition's paired stage results (computed once per
condition, clean runs shared across conditions) and asserts the threshold from
the user's ``[tool.wmrobust]`` table or the shipped defaults, through one
:class:`~pytest_wmrobust.checks.StageCheck` per stage.
"""

import pytest

from pytest_wmrobust import checks
from pytest_wmrobust.fixtures.wm_fixture import WmFixture


def test_representation_shift(condition: str, wm: WmFixture) -> None:
    value = wm.result(condition).internal["d_repr"]
    wm.verdict(
        checks.representation(value, wm.threshold("repr_max", condition)),
        condition,
        f"largest: {wm.drivers(condition, 'd_repr')}",
    )


def test_prediction_residual(condition: str, wm: WmFixture) -> None:
    value = wm.result(condition).internal["residual"]
    wm.verdict(
        checks.prediction(value, wm.threshold("residual_max", condition)),
        condition,
        f"largest: {wm.drivers(condition, 'residual')}",
    )


def test_planner_preference(condition: str, wm: WmFixture) -> None:
    stage = wm.result(condition).internal
    check = checks.planning(stage["same_top_fraction"], wm.threshold("same_top_min", condition))
    wm.verdict(
        check,
        condition,
        f"same-top {stage['same_top']}/{stage['n']}, median rank {stage['median_rank']}, "
        f"median regret {stage['median_regret']:.3g}, "
        f"worst clean-winner ranks: {wm.drivers(condition, 'clean_winner_rank')}",
    )


def test_task_outcome(condition: str, wm: WmFixture) -> None:
    out = wm.result(condition).outcome
    if out is None:
        pytest.skip("Stage 4 not measured: recorded episodes (--wm-episodes) have no closed loop to run")
    check = checks.outcome(out["ci_low"], wm.threshold("dsr_lower_min", condition), out["n"])
    wm.verdict(
        check,
        condition,
        f"dSR = {out['dsr']:+.2f} [{out['ci_low']:+.2f}, {out['ci_high']:+.2f}]; SR "
        f"{out['sr_clean']:.0%} -> {out['sr_degraded']:.0%}, {out['down_flips']} down-flips, "
        f"{out['up_flips']} up-flips",
    )
