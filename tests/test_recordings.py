"""Recorded episodes (``--wm-episodes``): the format's checks, start points, and Stages 1-3 equal to the
simulator path's on the simulator's own episodes recorded in the format."""

import dataclasses
import json

import numpy as np
import pytest

from pytest_wmrobust import degradations, recordings, stages
from pytest_wmrobust.session import WmSession
from pytest_wmrobust.settings import RunSettings


def episode(path, steps=40, **overrides):
    fields = {
        "frames": np.zeros((steps, 8, 8, 3), np.uint8),
        "actions": np.zeros((steps, 5), np.float32),
        "proprio": np.zeros((steps, 6), np.float32),
    } | overrides
    np.savez(path, **{k: v for k, v in fields.items() if v is not None})
    return path


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"frames": None}, "no field 'frames'; an episode has frames, actions"),
        (
            {"frames": np.zeros((40, 8, 8, 3), np.float32)},
            "frames must be (T, H, W, 3) uint8, got (40, 8, 8, 3) float32",
        ),
        ({"actions": np.zeros((39, 5), np.float32)}, "actions must be (40, n) numbers, one row per frame"),
        ({"actions": np.full((40, 5), np.nan, np.float32)}, "actions has a non-finite value at row 0"),
        ({"proprio": np.zeros((40,), np.float32)}, "proprio must be (40, n) numbers"),
        ({"goal_frame": np.zeros((4, 4, 3), np.uint8)}, "goal_frame must be one frame like the others, (8, 8, 3)"),
        ({"goal_frame": np.zeros((8, 8, 3), np.uint8)}, "goal_proprio goes with goal_frame"),
        ({"fps": np.array(-1.0)}, "fps must be one positive number"),
        ({"actions": np.array([object()] * 40, dtype=object)}, "field 'actions' cannot be read without running code"),
    ],
)
def test_a_malformed_episode_names_the_file_and_the_field(tmp_path, overrides, message):
    path = episode(tmp_path / "bad.npz", **overrides)
    with pytest.raises(recordings.EpisodeError) as err:
        recordings.read(path)
    assert str(path) in str(err.value) and message in str(err.value)


def test_unreadable_files_empty_folders_and_short_episodes_are_clear_errors(tmp_path):
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(recordings.EpisodeError, match=r"junk.npz: not a readable \.npz episode"):
        recordings.load_folder(tmp_path)
    with pytest.raises(recordings.EpisodeError, match=r"none: not a folder of \.npz episodes"):
        recordings.load_folder(tmp_path / "none")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(recordings.EpisodeError, match=r"no \.npz episode in it"):
        recordings.load_folder(empty)
    short = recordings.read(episode(tmp_path / "short.npz", steps=30))
    with pytest.raises(recordings.EpisodeError, match="each needs at least 31 frames"):
        recordings.starts([short], history=3, frameskip=5)
    with pytest.raises(recordings.EpisodeError, match="actions have 5 columns; the model dinowm acts in 7"):
        recordings.check_actions([short], 7, "dinowm")


def test_start_points_count_back_from_the_last_step_with_a_goal():
    frames = np.arange(76, dtype=np.uint8)[:, None, None, None] * np.ones((1, 8, 8, 3), np.uint8)
    r = recordings.Recording(
        recordings.Path("ep.npz"), frames, np.zeros((76, 5), np.float32), None, None, None, {}, "d"
    )
    points = recordings.starts([r], history=3, frameskip=5, stride=10, goal_offset=20)
    assert [p.t for p in points] == [15, 25, 35, 45, 55]  # 55 = 75 - 20; none before 10 steps of history
    assert points[0].id == "ep@15" and len(points[0].frames) == 16 and len(points[0].actions) == 15
    goal_frame, _ = points[-1].goal
    assert (goal_frame == 75).all()  # the frame goal_offset steps after the last start
    with_goal = recordings.Recording(r.path, frames, r.actions, None, frames[0], None, {}, "d")
    assert [p.t for p in recordings.starts([with_goal], 3, 5, 30, 20)] == [15, 45, 75]  # its own goal: to the end


@pytest.mark.slow
def test_the_simulators_own_tasks_recorded_give_the_simulator_paths_stage_1_3_numbers(pytester, tmp_path):
    """Every scene-drawer task recorded (pre-roll and goal: d_step is a median over all of them), then two
    tasks through --wm-episodes against the simulator path's first planning call, to 1e-6. The simulator task
    is named as its recorded start (``<task>@30``), since seeds (the planner's, a condition's) derive from it."""
    folder = tmp_path / "episodes"
    folder.mkdir()
    recordings.record_tasks("scene-drawer", list(range(50)), folder)
    conditions, picked = ("low_light", "delay_5"), (0, 3)
    pytester.makepyprojecttoml("[tool.wmrobust]\nrepr_max = 1e9\nresidual_max = 1e9\nsame_top_min = 0.0\n")
    result = pytester.runpytest_subprocess(
        "-p", "no:cacheprovider", "--wm=dinowm", "--suite=sensing", "--wm-profile=smoke", f"--wm-episodes={folder}",
        "--wm-episode-stride=30", f"--wm-tasks={','.join(map(str, picked))}", f"--wm-conditions={','.join(conditions)}",
        "--wm-report=out", "-n", "2",
    )  # fmt: skip
    result.assert_outcomes(passed=6, skipped=2)  # Stage 4 skipped: not measured
    report = json.loads((pytester.path / "out" / "report.json").read_text())
    session = WmSession(RunSettings(wm="dinowm", suite=None, seed=0, tasks=picked, profile="smoke"), tmp_path / "c")
    assert report["d_step"] == pytest.approx(session.d_step, rel=1e-6)
    for name in conditions:
        rows = {r["task"]: r for r in report["conditions"][name]["per_task"]}
        assert list(rows) == [f"scene-drawer-{i:03d}@30" for i in picked]
        for task in session.tasks:
            task = dataclasses.replace(task, id=f"{task.id}@30")
            call = session.agent.first_call(task, degradations.make(name), 0, session.goal(task))
            sim = stages.internal_stages(session.agent, call, session.goal(task), session.d_step).to_dict()
            got = rows[task.id]
            for key, value in sim.items():
                assert got[key] == pytest.approx(value, rel=1e-6, abs=1e-6, nan_ok=True), (name, task.id, key)
