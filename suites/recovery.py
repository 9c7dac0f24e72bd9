"""--suite=recovery: does restoring only the latest history entry move the plan toward the clean one?

For the delay conditions (or the temporal ones named with ``--wm-conditions``),
at each task's start state the planner plans from the degraded window, from
the degraded window with its latest entry restored, and from the clean window
(same seed). The test asserts that in at least ``recovery_min`` of the pairs
(tasks whose degraded plan differs from the clean one) the restored plan is
nearer the clean plan; the report gives the median relative decrease of that
distance for the first action and for the whole sequence.
"""

import pytest

from pytest_wmrobust import checks
from pytest_wmrobust.fixtures.wm_fixture import WmFixture

CONDITIONS = ("delay_5", "delay_10")


def test_restoring_the_latest_entry_moves_the_plan_toward_clean(condition: str, wm: WmFixture) -> None:
    found = wm.recovery(condition)
    wm.add_to_report("recovery", found)
    s = found["summary"]
    if s["pairs"] == 0:
        pytest.skip(f"{condition}: no task's degraded plan differed from the clean one; nothing to restore")
    check = checks.recovery(s["toward_clean_fraction"], wm.threshold("recovery_min", condition))
    wm.verdict(
        check,
        condition,
        f"restoring the latest entry moved the plan toward clean in {s['toward_clean']}/"
        f"{s['pairs']} pairs; median decrease of the distance to the clean plan: first action "
        f"{s['median_decrease_first_action']:+.1%}, sequence {s['median_decrease_sequence']:+.1%}",
    )
