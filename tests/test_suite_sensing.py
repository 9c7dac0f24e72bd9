"""The sensing suite through real pytest runs: stages, reports, thresholds, clean-run reuse, xdist equivalence.

A randomly initialised DINO-WM and the ``smoke`` planner profile keep these runs
short: they test the plumbing (real rendering, real model, real xdist), not the
model's robustness, which the shipped model's own runs report.
"""

import base64
import json

import pytest

pytestmark = pytest.mark.slow


def numbers(report):
    """Every measured value of a report, without wall-clock timings (which no two runs share)."""

    def strip(value):
        if isinstance(value, dict):
            return {k: strip(v) for k, v in value.items() if k != "plan_seconds"}
        return [strip(v) for v in value] if isinstance(value, list) else value

    return strip({c: {"stages": r["stages"], "per_task": r["per_task"]} for c, r in report["conditions"].items()})


def test_same_numbers_with_and_without_xdist(pytester, suite_run, run_follows_report):
    """Each run has its own cache, so every number below was computed by the run that reports it."""
    serial = suite_run("--wm-report=serial", "--wm-cache=c0", "-n", "0")
    parallel = suite_run("--wm-report=parallel", "--wm-cache=c2", "-n", "2")
    a = json.loads((pytester.path / "serial" / "report.json").read_text())
    b = json.loads((pytester.path / "parallel" / "report.json").read_text())
    run_follows_report(serial, a)
    run_follows_report(parallel, b)
    assert serial.ret == parallel.ret
    for r in (a, b):
        assert r["schema"] == "pytest-wmrobust/report" and r["version"] == 1 and len(r["checks"]) == 8
    assert json.dumps(numbers(a), sort_keys=True) == json.dumps(numbers(b), sort_keys=True)
    assert [c["passed"] for c in a["checks"]] == [c["passed"] for c in b["checks"]]
    # live progress on the controller, also from xdist workers: 2 tasks x (clean + 2 conditions) episodes
    for result in (serial, parallel):
        result.stdout.fnmatch_lines(["wmrobust: 1/6 episodes (17%)*", "wmrobust: 6/6 episodes (100%)*done*"])
    # xdist's explicit gateways (the form remote machines take: --tx ssh=host//python=...) give the same numbers.
    gateways = suite_run("--wm-report=gateways", "--wm-cache=ct", "--tx", "2*popen", "--dist", "load")
    assert gateways.ret == serial.ret
    c = json.loads((pytester.path / "gateways" / "report.json").read_text())
    run_follows_report(gateways, c)
    assert json.dumps(numbers(c), sort_keys=True) == json.dumps(numbers(a), sort_keys=True)
    # The paired design: each task's clean run is computed once per cache and reused by the other condition;
    # each (condition, task) once, also when two workers share a condition's tasks.
    assert a["clean_runs"] == {"computed": 2, "reused": 2, "rejected": 0}
    assert a["degraded_runs"] == {"computed": 4, "reused": 0, "rejected": 0}
    for r in (b, c):
        assert r["clean_runs"]["computed"] == 2 and r["degraded_runs"]["computed"] == 4, (
            r["clean_runs"],
            r["degraded_runs"],
        )
    # A rerun on a finished cache (an interrupted run resumed, or a report rebuilt) computes nothing and agrees.
    again = suite_run("--wm-report=again", "--wm-cache=c0", "-n", "2")
    d = json.loads((pytester.path / "again" / "report.json").read_text())
    run_follows_report(again, d)
    assert again.ret == serial.ret and json.dumps(numbers(d), sort_keys=True) == json.dumps(numbers(a), sort_keys=True)
    assert d["clean_runs"]["computed"] == 0 and d["degraded_runs"]["computed"] == 0


def test_terminal_table_reports_and_threshold_file(pytester, suite_run):
    pytester.makefile(
        ".toml",
        pyproject="[tool.wmrobust]\nresidual_max = 1e9\nrepr_max = 1e9\nsame_top_min = 0\n"
        "dsr_lower_min = -1\n[tool.wmrobust.conditions.delay_5]\nrepr_max = 1e-9\n",
    )
    result = suite_run("--wm-report=out")
    result.assert_outcomes(passed=7, failed=1)
    result.stdout.fnmatch_lines(
        [
            "*representation_shift under delay_5: d_repr = *, needs d_repr < 1e-09; largest: scene-drawer-00*",
            "*wmrobust: stage-wise sensing robustness*",
            "condition*S1 D_repr*S2 D5/Dctx*same-top*dSR [[]95% CI[]]*",
            "low_light *",
            "delay_5 *representation_shift*",
            "*clean runs computed 2, reused 2; degraded runs computed 4, reused 0*",
            "FAILED *sensing.py::test_representation_shift[[]delay_5[]]*",
        ]
    )
    report = json.loads((pytester.path / "out" / "report.json").read_text())
    assert report["thresholds"]["values"]["delay_5"]["repr_max"] == 1e-9
    assert report["thresholds"]["values"]["low_light"]["repr_max"] == 1e9
    assert (pytester.path / "out" / "report.md").read_text().startswith("# wmrobust report: dinowm on scene-drawer")
    assert "data:image/png;base64," in (pytester.path / "out" / "report.html").read_text()


def test_malformed_threshold_file_is_a_usage_error_with_the_line(pytester, suite_run):
    pytester.makefile(".toml", wmrobust="residual_max = 0.5\nsame_top_min = = 3\n")
    result = suite_run()
    assert result.ret == pytest.ExitCode.USAGE_ERROR
    result.stderr.fnmatch_lines(["*wmrobust.toml: not valid TOML: *line 2*"])
    pytester.makefile(".toml", wmrobust="residual_mx = 0.5\n")
    suite_run().stderr.fnmatch_lines(["*unknown key 'residual_mx'; allowed here: *residual_max*"])


def test_release_gate_passes_on_itself_and_fails_on_a_regression(pytester, suite_run):
    suite_run("--wm-report=base")
    base = pytester.path / "base" / "report.json"
    same = suite_run(f"--wm-compare={base}", "--wm-compare-fail=residual=0,sr_degraded=0")
    same.stdout.fnmatch_lines(
        ["*wmrobust: release gate*", "*release gate against *: 0 regression(s) in 4 comparisons*"]
    )
    better = json.loads(base.read_text())
    better["conditions"]["delay_5"]["stages"]["internal"]["residual"] -= 0.5  # a baseline that was clearly better
    (pytester.path / "better.json").write_text(json.dumps(better))
    worse = suite_run("--wm-compare=better.json", "--wm-compare-fail=residual=0.1")
    assert worse.ret == pytest.ExitCode.TESTS_FAILED
    worse.stdout.fnmatch_lines(["delay_5 *residual*REGRESSED*", "*1 regression(s) in 2 comparisons*"])
    assert worse.parseoutcomes().get("failed", 0) == same.parseoutcomes().get("failed", 0)  # the gate adds no test


@pytest.mark.parametrize(
    "args, message",
    [
        (["--wm-compare=nothere.json"], "*--wm-compare *nothere.json: cannot read a report*"),
        (["--wm-compare=base/report.json", "--wm-compare-fail=speed=3"], "*bad rule 'speed=3'*"),
        (
            ["--wm-compare=base/report.json", "--wm-seed=5"],
            "*baseline ran other settings (seed: baseline 0, this run 5; *",
        ),
    ],
)
def test_gate_refuses_bad_baselines_and_rules(pytester, suite_run, args, message):
    (pytester.path / "base").mkdir()
    (pytester.path / "base" / "report.json").write_text(
        json.dumps(
            {
                "schema": "pytest-wmrobust/report",
                "version": 1,
                "env": "scene-drawer",
                "seed": 0,
                "profile": "smoke",
                "taskset": {"tasks": 2},
                "conditions": {},
            }
        )
    )
    # (a baseline from an earlier stack, planner or task-set version is named in the same message)
    result = suite_run(*args)
    assert result.ret == pytest.ExitCode.USAGE_ERROR
    result.stderr.fnmatch_lines([message])


def test_failures_read_as_verdicts_and_undecidable_checks_are_skipped_with_their_reason(pytester, suite_run):
    """2 tasks cannot decide Stage 4 at dsr_lower_min -0.25 (no outcome could pass): a skip saying so, not a red test;
    a failed stage shows its verdict line, not the test's source or the plugin's internals."""
    pytester.makefile(".toml", pyproject="[tool.wmrobust]\nrepr_max = 1e-9\n")
    result = suite_run("--wm-report=out", "--wm-conditions=low_light", "-rs")
    result.assert_outcomes(failed=1, skipped=1, passed=result.parseoutcomes().get("passed", 0))
    out = result.stdout.str()
    assert "WmFixture(" not in out and "def test_representation_shift" not in out
    result.stdout.fnmatch_lines(
        [
            "*representation_shift under low_light: d_repr = *, needs d_repr < 1e-09; largest: scene-drawer-00*",
            "checks: * passed, 1 failed, 1 undecidable (undecidable: at least 12 tasks decide it)",
            "SKIPPED *undecidable: task_outcome under low_light*",
        ]
    )
    report = json.loads((pytester.path / "out" / "report.json").read_text())
    outcome = next(c for c in report["checks"] if c["check"] == "task_outcome")
    assert outcome["outcome"] == "undecidable" and "at least 12 tasks" in outcome["undecidable"]
    # the HTML shows what the model saw on the worst task, clean above degraded; the picture sits beside the report
    frames = report["frames"]["low_light"]
    assert frames["task"] in {"scene-drawer-000", "scene-drawer-001"} and frames["why"]
    picture = (pytester.path / "out" / frames["file"]).read_bytes()
    assert (
        picture.startswith(b"\xff\xd8")
        and base64.b64encode(picture).decode() in (pytester.path / "out" / "report.html").read_text()
    )
    long = suite_run("--wm-conditions=low_light", "--tb=long", "-k", "representation")
    assert "def test_representation_shift" in long.stdout.str()  # whoever wants the traceback still gets it
