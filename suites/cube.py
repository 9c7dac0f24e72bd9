"""--suite=cube: the paper's secondary evaluation, Cube x {low_light, motion_blur, delay_10}.

Run both models in one command: ``pytest --wm=dinowm,lewm --suite=cube`` (the
cube task set is the default env of this suite). The four stage tests are the
sensing suite's, but this module sets ``CLEAN_SOLVED_ONLY``: each model is
evaluated only on the tasks it solves under clean sensing, so the denominators
differ per model. Stage 1 is normalised by each model's own clean one-step
change. The report prints the table in the layout of the paper's Table 2.
"""

from pytest_wmrobust.suites.sensing import (  # noqa: F401 - collected here, with this module's settings
    test_planner_preference,
    test_prediction_residual,
    test_representation_shift,
    test_task_outcome,
)

CONDITIONS = ("low_light", "motion_blur", "delay_10")
CLEAN_SOLVED_ONLY = True  # read by the ``wm`` fixture
