"""--suite=frontier: for each condition, the mildest severity at which each internal stage check fails.

Bisection on the run's fixed tasks (see :mod:`pytest_wmrobust.frontier`), to
``2**-N`` of the searched range with ``--wm-frontier-steps N``. A test fails
when its stage already breaks at or before the paper's setting of the
condition (its default parameters): the model has no margin there. Every
breaking point, passing or not, goes to the report with its plot.
"""

import pytest

from pytest_wmrobust.fixtures.frontier import FrontierFixture


@pytest.mark.parametrize("stage", ["representation", "prediction", "planning"])
def test_breaking_point_lies_beyond_the_paper_setting(condition: str, stage: str, frontier: FrontierFixture) -> None:
    found = frontier.search(condition)[stage]
    frontier.record(found)
    assert found.beyond_reference, f"{condition} {stage} ({found.metric} vs {found.threshold:g}): {found.describe()}"
