"""--suite=fuzz: Hypothesis draws condition parameters and a task; Stages 1-3 must hold (no closed loop).

Per condition, three tests:

* ``test_stage_checks_hold_for_drawn_parameters``: every internal stage check
  holds on one task for parameters drawn over the condition's valid range
  (Stage 1 and 2 with the sensing suite's thresholds; Stage 3 per task: the
  clean winner's regret at most ``regret_max``, see :mod:`pytest_wmrobust.checks`);
  a violation shrinks to the mildest failing parameters.
* ``test_more_severe_never_shifts_less`` (CheckList's DIR test): along the
  condition's severity (:mod:`pytest_wmrobust.severity`), a more severe setting
  must not give a smaller Stage 1 shift on the same task, within the range
  where the property is expected (``monotone_until``: while half the frame
  still shows the scene). Tolerance: 5% of the milder shift plus 0.05 d_step,
  so float noise is not a finding.
* ``test_kept_example``: examples kept in ``[tool.wmrobust.fuzz]``, rerun as given.

Effort is set by ``--wm-fuzz-profile`` (quick for CI, thorough to hunt).
"""

from typing import Any

from hypothesis import given, settings
from hypothesis import strategies as st

from pytest_wmrobust import strategies
from pytest_wmrobust.fixtures.fuzz import FuzzFixture
from pytest_wmrobust.severity import SEVERITIES

DIR_RELATIVE, DIR_ABSOLUTE = 0.05, 0.05

# The two @given tests below stay exactly as written: with the quick profile (derandomized), Hypothesis seeds
# their draws from their source and signature, so annotating or reformatting them would change every finding.


@settings(settings.get_profile("wmrobust"))
@given(draw=st.data())
def test_stage_checks_hold_for_drawn_parameters(condition, fuzz, draw):
    params = draw.draw(strategies.params(condition), label="params")
    task = draw.draw(fuzz.task, label="task")
    fuzz.check(condition, params, task)


@settings(settings.get_profile("wmrobust"))
@given(draw=st.data())
def test_more_severe_never_shifts_less(condition, fuzz, draw):
    severity = SEVERITIES[condition]
    until = severity.monotone_until
    milder = until * draw.draw(st.integers(0, 99), label="milder severity (% of the DIR range)") / 100
    step = until * draw.draw(st.integers(1, 100), label="severity step (% of the DIR range)") / 100
    harsher = min(until, milder + step)
    task = draw.draw(fuzz.task, label="task")
    mild, harsh = severity.params(milder), severity.params(harsher)
    d_mild, d_harsh = fuzz.shift(condition, mild, task), fuzz.shift(condition, harsh, task)
    allowed = d_mild * (1 - DIR_RELATIVE) - DIR_ABSOLUTE
    if d_harsh < allowed:
        fuzz.record_direction({"condition": condition, "task": task, "milder": mild, "harsher": harsh,
                               "d_repr_milder": d_mild, "d_repr_harsher": d_harsh})
        raise AssertionError(f"{condition}: D_repr fell from {d_mild:.3g} at {mild} to {d_harsh:.3g} at the more severe "
                             f"{harsh} on task {task} (tolerance: {DIR_RELATIVE:.0%} + {DIR_ABSOLUTE} d_step)")


def test_kept_example(kept_example: dict[str, Any], fuzz: FuzzFixture) -> None:
    params = {k: v for k, v in kept_example.items() if k not in ("condition", "task")}
    fuzz.check(kept_example["condition"], params, kept_example["task"])
