"""--suite=calibrate: each stage check on the model's own noise floor, and the thresholds it suggests.

No condition is applied: each stage is measured where only what a run cannot control varies (the window one
env step older, the pre-roll re-rendered, another planner seed; see :mod:`pytest_wmrobust.calibration`), on
the run's tasks (on recorded episodes, ``--wm-episodes``: the window one step older, Stages 1-3 only). Each
test judges the run's threshold on that noise floor the way the suites judge a condition: a threshold that
clean noise alone fails cannot tell a degradation from nothing. The per-task Stage 3 check (fuzzing and
breaking points) may fail on at most 5% of the tasks. Every test, passing or not, records the floor and the
threshold suggested from it (``--wm-calibrate-margin`` beyond it); the report lists them and writes them as a
``[tool.wmrobust.models.<model>]`` block to ``suggested-thresholds.toml``.
"""

import pytest

from pytest_wmrobust import calibration
from pytest_wmrobust.fixtures.wm_fixture import WmFixture

CONDITIONS = ()  # no condition: the noise sources take their place


def progress_units(recorded: bool) -> int:
    """Progress units per task: the clean episode and one per noise source (recorded: the one-step-older only)."""
    return 1 if recorded else 1 + len(calibration.SOURCES)


@pytest.mark.parametrize("stage", list(calibration.STAGES))
def test_threshold_clears_the_noise_floor(stage: str, wm: WmFixture) -> None:
    sources = calibration.sources_for(stage, wm.session.recorded)
    if not sources:
        pytest.skip(f"{stage} not measured: recorded episodes (--wm-episodes) have no closed loop to re-seed")
    floors = wm.session.noise_floor(sources)
    key, metric = calibration.STAGES[stage]
    check, source = calibration.judge(stage, floors, lambda k: wm.threshold(k, "clean"))
    suggested = calibration.suggest(floors, wm.state.settings.calibrate_margin)
    wm.add_to_report(
        "calibration",
        {
            "stage": stage,
            "threshold_key": key,
            "threshold": wm.threshold(key, "clean"),
            "metric": metric,
            "source": source,
            "check": check.to_dict(),
            "floor": calibration.stage_floor(stage, floors),
            "suggested": suggested.get(key),
            "margin": wm.state.settings.calibrate_margin,
        },
    )
    hint = f"suggested {key} = {suggested[key]['value']:g}: {suggested[key]['derivation']}" if key in suggested else ""
    wm.verdict(check, f"noise: {source}", f"{calibration.SOURCES[source]}; {hint}")
