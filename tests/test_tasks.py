"""The shipped task sets: format, eligibility, and that every goal is reachable by replaying the oracle."""

import pytest

from pytest_wmrobust import envs, tasks
from pytest_wmrobust.planning import CEMSettings


@pytest.fixture(scope="module", params=tasks.ENVS)
def taskset(request):
    return tasks.load(request.param)


@pytest.fixture(scope="module")
def env(taskset):
    e = envs.make(taskset.env)
    yield e
    e.close()


def test_shipped_sets_have_50_tasks_and_their_rules(taskset):
    assert len(taskset) == 50 and taskset.meta["format_version"] == tasks.FORMAT_VERSION
    assert taskset.meta["preroll"] >= 30 and taskset.meta["goal_offset"] == 20
    assert taskset.tolerance == 0.04 and len(taskset.version) == 64
    plan_steps = CEMSettings().execute * 5
    assert taskset.budget >= 2 * plan_steps  # replan-eligible: at least two planning calls fit the budget
    assert all(len(t.preroll_states) == taskset.meta["preroll"] + 1 for t in taskset.tasks)
    if taskset.env == "scene-drawer":
        assert sorted({t.direction for t in taskset.tasks}) == ["close", "open"]
        assert sum(t.direction == "open" for t in taskset.tasks) == 25


@pytest.mark.slow  # builds the env and renders every task
def test_no_task_is_solved_at_its_start(taskset, env):
    for task in taskset.tasks:
        env.reset_to(task.start_state)
        assert not env.success(task.goal_state, taskset.tolerance), task.id
        assert env.terminal_error_mm(task.goal_state) > 1000 * taskset.tolerance


@pytest.mark.slow  # builds the env and renders every task
def test_every_goal_is_reached_by_replaying_the_oracle(taskset, env):
    for task in taskset.tasks:
        env.reset_to(task.start_state)
        reached = False
        for action in task.oracle_actions:
            env.step(action)
            reached |= env.success(task.goal_state, taskset.tolerance)
        assert reached, task.id
        assert env.get_state() == task.goal_state  # the stored goal is exactly where the oracle went


@pytest.mark.slow  # builds the env and renders every task
def test_preroll_replays_to_the_start_and_renders_as_stored(taskset, env):
    for task in taskset.tasks[:: max(1, len(taskset) // 5)]:
        env.reset_to(task.preroll_states[0])
        for action in task.preroll_actions:
            env.step(action)
        assert env.get_state() == task.start_state, task.id
        assert tasks.frame_sha(env.reset_to(task.start_state)) == task.start_frame_sha
        assert tasks.frame_sha(env.reset_to(task.goal_state)) == task.goal_frame_sha


def test_damaged_or_missing_task_set_is_a_clear_error(tmp_path):
    with pytest.raises(tasks.TaskSetError, match="does not exist"):
        tasks.load(tmp_path / "none.npz")
    good = tasks.shipped_path("cube").read_bytes()
    bad = tmp_path / "bad.npz"
    bad.write_bytes(good[: len(good) // 2])
    with pytest.raises(tasks.TaskSetError, match=r"bad\.npz: corrupted or truncated task set"):
        tasks.load(bad)
