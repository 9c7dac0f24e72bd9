"""--suite=cube: the paper's secondary evaluation, Cube x {low_light, motion_blur, delay_10}.

Run both models in one command: ``pytest --wm=dinowm,lewm --suite=cube`` (the
cube task set is the default env of this suite). Each model is evaluated only
on the tasks it solves under clean sensing, so the denominators differ per
model; Stage 1 is normalised by each model's own clean one-step change. The
report prints the table in the layout of the paper's Table 2.
"""

from pytest_wmrobust.stats import tango_ci

CONDITIONS = ("low_light", "motion_blur", "delay_10")


def test_representation_shift(condition, wm):
    value = wm.result(condition, clean_solved_only=True).stage123["d_repr"]
    tau = wm.threshold("repr_max", condition)
    wm.record("representation_shift", condition, "d_repr", value, tau, value < tau, clean_solved_only=True)
    assert value < tau, f"{wm.model}: Stage 1 D_repr = {value:.3f} >= {tau} under {condition}"


def test_prediction_residual(condition, wm):
    value = wm.result(condition, clean_solved_only=True).stage123["residual"]
    tau = wm.threshold("residual_max", condition)
    wm.record("prediction_residual", condition, "D5/Dcontext", value, tau, value < tau, clean_solved_only=True)
    assert value < tau, f"{wm.model}: Stage 2 D5/Dcontext = {value:.3f} >= {tau} under {condition}"


def test_planner_preference(condition, wm):
    stage = wm.result(condition, clean_solved_only=True).stage123
    k = wm.threshold("same_top_min", condition)
    value = stage["same_top_fraction"]
    wm.record("planner_preference", condition, "same_top_fraction", value, k, value >= k, clean_solved_only=True)
    assert value >= k, (f"{wm.model}: Stage 3 same-top {stage['same_top']}/{stage['n']} = {value:.2f} < {k} under "
                        f"{condition}; median rank {stage['median_rank']}")


def test_task_outcome(condition, wm):
    out = wm.result(condition, clean_solved_only=True).stage4
    floor = wm.threshold("dsr_lower_min", condition)
    value = out["ci_low"]
    wm.record("task_outcome", condition, "dSR_ci_low", value, floor, value > floor, clean_solved_only=True)
    best = tango_ci(0, 0, out["n"])[0]
    note = f" (with {out['n']} clean-solved tasks even no flips gives {best:+.2f})" if best <= floor else ""
    assert value > floor, (f"{wm.model}: Stage 4 dSR = {out['dsr']:+.2f} [{out['ci_low']:+.2f}, {out['ci_high']:+.2f}] "
                           f"under {condition}: lower bound <= {floor}; {out['down_flips']} down-flips of {out['n']}{note}")
