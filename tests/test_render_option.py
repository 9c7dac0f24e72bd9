"""``--wm-render fast|ogbench``: the option, the stack records it gives, the task sets' ogbench frame digests
(sidecar files) and the start-frame check against them, and a real run in OGBench's default render."""

import json
import os
from dataclasses import asdict
from pathlib import Path

import pytest

from pytest_wmrobust import envs, frame_digests, preflight, registry, stack, tasks
from pytest_wmrobust.settings import RunSettings

EXAMPLE_REPORT = Path(__file__).resolve().parents[1] / "docs" / "example-report" / "report.json"


@pytest.mark.parametrize(
    "args, ini, message",
    [
        (["--wm=dinowm", "--wm-render=pretty"], "", "*--wm-render: unknown render 'pretty'; allowed: fast, ogbench*"),
        (
            ["--wm=dinowm"],
            "[pytest]\nwm_render = OGBench\n",
            "*ini option 'wm_render': unknown render 'OGBench'; allowed: fast, ogbench*",
        ),
    ],
)
def test_unknown_render_is_a_usage_error(pytester, args, ini, message):
    if ini:
        pytester.makeini(ini)
    result = pytester.runpytest(*args)
    assert result.ret == pytest.ExitCode.USAGE_ERROR
    result.stderr.fnmatch_lines([message])


def test_render_names_and_settings_agree():
    assert tuple(envs.RENDERS) == registry.RENDERS
    assert envs.ENV_NAMES == registry.ENVS  # the env names option parsing knows are the envs there are
    assert envs.RENDERS["fast"] is envs.FAST and envs.RENDERS["ogbench"] is envs.OGBENCH_DEFAULT
    with pytest.raises(ValueError, match="unknown render 'pretty'; allowed: fast, ogbench"):
        stack.simulator("pretty")


def test_stack_records_differ_between_renders_and_fast_is_todays():
    fast, ogbench = stack.simulator(), stack.simulator("ogbench")
    assert stack.simulator("fast") == fast and fast["render"] == asdict(envs.FAST)
    # today's record: what the committed task sets and example report hold (package versions aside)
    assert fast["render"] == tasks.load("scene-drawer").simulator["render"] == tasks.load("cube").simulator["render"]
    assert json.loads(EXAMPLE_REPORT.read_text())["numerics"]["simulator"]["render"] == fast["render"]
    assert stack.numerics("cpu", "fp32") == stack.numerics("cpu", "fp32", "fast")
    assert ogbench["render"] == asdict(envs.OGBENCH_DEFAULT) != fast["render"]
    assert {k: v for k, v in ogbench.items() if k != "render"} == {k: v for k, v in fast.items() if k != "render"}
    assert stack.numerics("cpu", "fp32", "ogbench") != stack.numerics("cpu", "fp32")


def test_run_settings_carry_the_render_to_the_numerics(tmp_path):
    from pytest_wmrobust.session import WmSession

    made = {
        r: WmSession(RunSettings(wm="dinowm", suite=None, seed=0, render=r, precision="fp32"), tmp_path).numerics
        for r in registry.RENDERS
    }
    assert made["fast"] == stack.numerics("cpu", "fp32") and made["ogbench"] == stack.numerics("cpu", "fp32", "ogbench")


@pytest.mark.slow  # three env builds and eight renders, two of them at OGBench's quality
def test_sidecar_builder_matches_fresh_renders(tmp_path):
    taskset = tasks.load("cube")
    picked = taskset.tasks[:2]
    out = frame_digests.build("cube", "ogbench", n=2, out=tmp_path / "cube.ogbench-frames.json", command="test")
    built = frame_digests.load(taskset, "ogbench", out)
    assert built.taskset_version == taskset.version and built.simulator == stack.simulator("ogbench")
    env = envs.make("cube", envs.OGBENCH_DEFAULT)
    try:
        fresh = {
            t.id: (tasks.frame_sha(env.reset_to(t.start_state)), tasks.frame_sha(env.reset_to(t.goal_state)))
            for t in picked
        }
    finally:
        env.close()
    assert {t: (built.start[t], built.goal[t]) for t in built.start} == fresh
    assert all(fresh[t.id][0] != t.start_frame_sha for t in picked)  # another render: other pixels than fast's
    shipped = frame_digests.load(taskset, "ogbench")  # the committed sidecar is of this stack and task set
    assert len(shipped.start) == len(taskset) and all(shipped.start[t] == built.start[t] for t in built.start)
    # the same builder in the fast render reproduces the digests the task set itself stores
    fast = frame_digests.render_digests(taskset, "fast", picked)
    assert [(r["start_frame_sha"], r["goal_frame_sha"]) for r in fast] == [
        (t.start_frame_sha, t.goal_frame_sha) for t in picked
    ]


def _ogbench_run(allow_drift=False):
    return RunSettings(wm="dinowm", suite=None, seed=0, env="cube", tasks=1, render="ogbench", allow_drift=allow_drift)


def test_missing_or_foreign_sidecar_is_an_error_that_says_how_to_build_it(tmp_path, monkeypatch):
    taskset, sidecar = tasks.load("cube"), tmp_path / "cube.ogbench-frames.json"
    shipped = json.loads(frame_digests.sidecar_path("cube", "ogbench").read_text())
    monkeypatch.setattr(frame_digests, "sidecar_path", lambda env, render: sidecar)
    with pytest.raises(
        preflight.PreflightError,
        match=r"--wm-render ogbench: cube task set: no ogbench frame digests "
        r".*cube.ogbench-frames.json does not exist\); build them with python -m pytest_wmrobust.tasks "
        r"frames --env cube --render ogbench; or pass --wm-allow-drift",
    ):
        preflight.simulator(_ogbench_run(), taskset, taskset.tasks[:1])
    drift = preflight.simulator(_ogbench_run(allow_drift=True), taskset, taskset.tasks[:1])
    assert drift["summary"].startswith("start frames not checked") and drift["run_stack"] == stack.simulator("ogbench")
    sidecar.write_text(json.dumps(shipped | {"taskset_version": "0" * 64}))
    with pytest.raises(
        preflight.PreflightError,
        match=r"digests of another task set or render: taskset_version "
        rf"'0{{64}}' \(wanted '{taskset.version}'\); build them with",
    ):
        preflight.simulator(_ogbench_run(), taskset, taskset.tasks[:1])
    sidecar.write_text(json.dumps(shipped | {"tasks": shipped["tasks"][1:]}))
    with pytest.raises(
        preflight.PreflightError,
        match=r"its ogbench frame digests lack 1 of the run's tasks \(first: "
        r"cube-000\); rebuild them with python -m pytest_wmrobust.tasks frames --env cube",
    ):
        preflight.simulator(_ogbench_run(), taskset, taskset.tasks[:1])
    sidecar.write_text("{not json")
    with pytest.raises(preflight.PreflightError, match=r"cube.ogbench-frames.json: not a frame-digest file"):
        preflight.simulator(_ogbench_run(), taskset, taskset.tasks[:1])


TAMPER = """
import json
from pathlib import Path

import pytest_wmrobust.frame_digests as fd
import pytest_wmrobust.tasks as tasks

record = json.loads(tasks.shipped_path("scene-drawer").with_suffix(".ogbench-frames.json").read_text())
record["tasks"][0]["start_frame_sha"] = "0" * 64  # a tampered digest
Path("tampered.json").write_text(json.dumps(record))
fd.sidecar_path = lambda env, render: Path("tampered.json").resolve()
"""


@pytest.mark.slow
def test_tampered_sidecar_digest_stops_the_run(pytester, suite_run):
    pytester.makeconftest(TAMPER)
    result = suite_run("--wm-cache=cache", "--wm-render=ogbench", tasks="1", conditions="low_light")
    assert result.ret == pytest.ExitCode.USAGE_ERROR, result.stdout.str()[-2000:] + result.stderr.str()[-2000:]
    result.stderr.fnmatch_lines(
        [
            (
                "*scene-drawer task set, --wm-render ogbench: 1 of 1 start frames render differently "
                "(first: scene-drawer-000); ogbench digests made with mujoco *shadows*True*"
                "rebuild its ogbench frame digests on this one (python -m pytest_wmrobust.tasks frames "
                "--env scene-drawer --render ogbench), or pass --wm-allow-drift*"
            )
        ]
    )
    assert "Traceback" not in result.stderr.str()
    assert not list((pytester.path / "cache").glob("clean/*.json"))  # nothing was planned


@pytest.mark.slow
@pytest.mark.skipif(
    not os.environ.get("WMROBUST_LONG"),
    reason="about 8 minutes (the first ogbench run renders the "
    "whole task set's pre-rolls for d_step, 1,550 frames at ~0.2 s); WMROBUST_LONG=1 runs it",
)
def test_ogbench_run_records_its_render_and_keys_its_cache_apart(pytester, suite_run, run_follows_report):
    """Real runs; the ogbench one renders the whole task set's pre-rolls for d_step (~1550 frames, minutes)."""
    ogbench = suite_run(
        "--wm-cache=cache", "--wm-render=ogbench", "--wm-report=ogbench", tasks="1", conditions="low_light"
    )
    fast = suite_run(
        "--wm-cache=cache", "--wm-report=fast", tasks="1", conditions="low_light"
    )  # same cache: nothing of the ogbench run may be reused
    a, b = (json.loads((pytester.path / name / "report.json").read_text()) for name in ("ogbench", "fast"))
    run_follows_report(ogbench, a)
    run_follows_report(fast, b)
    assert (a["render"], b["render"]) == ("ogbench", "fast")
    assert a["numerics"]["simulator"]["render"] == asdict(envs.OGBENCH_DEFAULT)
    assert b["numerics"] == stack.numerics("cpu", b["numerics"]["precision"]) != a["numerics"]
    assert a["simulator_drift"] is None and b["simulator_drift"] is None  # both renders matched their digests
    assert b["clean_runs"]["computed"] == 1 and b["clean_runs"]["reused"] == 0
    assert b["degraded_runs"]["computed"] == 1 and b["degraded_runs"]["reused"] == 0
    assert a["d_step"] != b["d_step"]  # the model saw other pixels
