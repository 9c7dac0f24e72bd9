"""Bad input ends a real pytest run at start with exit status 4 and one line naming the option, before planning."""

import json

import pytest
import torch

from pytest_wmrobust.models.checkpoint import shipped_path

pytestmark = pytest.mark.slow  # each case starts pytest with the plugin, a model and the renderer

FACTORIES = """
def missing_interface(env, checkpoint, device):
    return None

def raises(env, checkpoint, device):
    raise RuntimeError("weights server unreachable")
"""


def start(pytester, *args, checkpoint=None):
    base = [
        "-p",
        "no:cacheprovider",
        "--suite=sensing",
        "--wm-tasks=1",
        "--wm-conditions=low_light",
        "--wm-profile=smoke",
    ]
    if not any(a.startswith("--wm=") for a in args):
        base.append("--wm=dinowm")
    if checkpoint is not None:
        base.append(f"--wm-checkpoint={checkpoint}")
    return pytester.runpytest_subprocess(*base, *args)


def assert_usage_error(pytester, result, pattern):
    assert result.ret == pytest.ExitCode.USAGE_ERROR, result.stdout.str()[-2000:] + result.stderr.str()[-2000:]
    result.stderr.fnmatch_lines([pattern])
    assert "Traceback" not in result.stderr.str() and "INTERNALERROR" not in result.stderr.str()
    assert not list((pytester.path / ".wmrobust-cache").glob("clean/*.json"))  # nothing was planned


@pytest.mark.parametrize(
    "args, pattern",
    [
        (["--wm-report=afile"], "*--wm-report *afile: exists and is not a folder*"),
        (["--wm-report=afile/sub"], "*--wm-report *afile/sub: cannot write there*"),
        (["--wm-tasks=999"], "*--wm-tasks 999: the scene-drawer set has 50 tasks; give at most 50*"),
        (["--wm-tasks=3,999"], "*--wm-tasks: task number(s) [[]999[]] out of range*"),
        (["--wm-tasks=,"], "*--wm-tasks ',' names no task*"),
        (
            ["--wm-conditions=low_light,low_light"],
            "*--wm-conditions: 'low_light,low_light' names low_light more than once*",
        ),
        (["--wm-device=bogus"], "*--wm-device: unknown device 'bogus'; allowed: cpu, cuda, cuda:N*"),
        (["--wm=nosuchpkg.mod:make"], "*--wm=nosuchpkg.mod:make: cannot import 'nosuchpkg.mod'*"),
        (["--wm=factories:absent"], "*--wm=factories:absent: module 'factories' has no 'absent'*"),
        (
            ["--wm=factories:missing_interface"],
            "*returned NoneType, which lacks the WorldModel interface (missing: name*",
        ),
        (
            ["--wm=factories:raises"],
            "*factories.raises(env='scene-drawer', *) raised RuntimeError: weights server unreachable*",
        ),
        (["--wm-checkpoint=garbage.pt"], "*garbage.pt: not a readable torch checkpoint*"),
        (["--wm-checkpoint=plain_dir"], "*checkpoint *plain_dir is a folder, but holds neither*"),
        (
            ["--wm-checkpoint=" + str(shipped_path("dinowm", "cube"))],
            "*were trained on cube data, but the run's env is scene-drawer; pass --wm-env cube*",
        ),
    ],
)
def test_bad_option_is_one_usage_error(pytester, args, pattern):
    pytester.makepyfile(factories=FACTORIES)
    (pytester.path / "afile").write_text("not a folder")
    (pytester.path / "garbage.pt").write_bytes(b"\x00not a checkpoint")
    (pytester.path / "plain_dir").mkdir()
    pytester.syspathinsert()
    assert_usage_error(pytester, start(pytester, *args), pattern)


def test_a_device_that_is_not_here(pytester, checkpoint):
    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU")
    assert_usage_error(
        pytester,
        start(pytester, "--wm-device=cuda:0", checkpoint=checkpoint),
        "*--wm-device cuda:0: no CUDA GPU is visible to this process*",
    )


@pytest.mark.parametrize(
    "text, pattern",
    [
        (b"[tool.wmrobust]\nconditions = 5\n", "*tool.wmrobust.conditions must be a table of condition names, got 5*"),
        (b"[tool.wmrobust]\nmodels = 'x'\n", "*tool.wmrobust.models must be a table of model names, got 'x'*"),
        (b"[tool]\nwmrobust = 5\n", "*tool.wmrobust must be a table, got 5*"),
        (b"[tool.wmrobust.fuzz]\nexamples = 5\n", "*tool.wmrobust.fuzz.examples must be a list of tables, got 5*"),
        (b"[tool.wmrobust]\nresidual_max = -0.5\n", "*residual_max = -0.5 must be a number > 0*"),
        (b"[tool.wmrobust]\nrepr_max = nan\n", "*repr_max = nan must be a number > 0*"),
        (b"[tool.wmrobust]\nsame_top_min = inf\n", "*same_top_min = inf must be a fraction in [[]0, 1[]]*"),
        (
            b"[tool.wmrobust.models.nosuch]\nrepr_max = 1\n",
            "*tool.wmrobust.models.nosuch: unknown world model 'nosuch'*",
        ),
    ],
)
def test_bad_threshold_file_is_one_usage_error(pytester, checkpoint, text, pattern):
    (pytester.path / "pyproject.toml").write_bytes(text)
    assert_usage_error(pytester, start(pytester, checkpoint=checkpoint), pattern)


def test_non_utf8_threshold_file(pytester, checkpoint):
    """(A non-UTF-8 pyproject.toml stops pytest itself before any plugin runs; wmrobust.toml is ours alone.)"""
    (pytester.path / "wmrobust.toml").write_bytes(b"residual_max = 0.5 # \xff\xfe\n")
    assert_usage_error(pytester, start(pytester, checkpoint=checkpoint), "*wmrobust.toml: not UTF-8 text*")


def test_threshold_file_is_found_whatever_the_option_form(pytester, checkpoint, tmp_path):
    """``--wm-cache /abs/dir`` (a space, not =) once made pytest take the path for the rootdir and skip the file."""
    (pytester.path / "pyproject.toml").write_text("[tool.wmrobust]\nresidual_max = -1\n")
    for form in (["--wm-cache", str(tmp_path / "cache")], [f"--wm-cache={tmp_path / 'cache'}"]):
        assert_usage_error(
            pytester, start(pytester, *form, checkpoint=checkpoint), "*residual_max = -1 must be a number > 0*"
        )


def test_non_utf8_hydra_yaml(pytester, tmp_path):
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    (run / "hydra.yaml").write_bytes(b"num_hist: 3\n\xff\xfe\n")
    (run / "checkpoints" / "model_latest.pth").write_bytes(b"")
    (run / "dinov2_vits14.pth").write_bytes(b"")
    assert_usage_error(pytester, start(pytester, checkpoint=run), "*hydra.yaml: not UTF-8 text*")


def test_empty_gate_rule_and_non_finite_limits(pytester, checkpoint):
    (pytester.path / "base.json").write_text(json.dumps({"schema": "pytest-wmrobust/report", "version": 1}))
    for rule, pattern in (
        ("", "*--wm-compare-fail: no rules given*"),
        ("residual=nan", "*limit of residual must be a finite number >= 0, got nan*"),
        ("residual=inf", "*limit of residual must be a finite number >= 0, got inf*"),
    ):
        assert_usage_error(
            pytester,
            start(pytester, "--wm-compare=base.json", f"--wm-compare-fail={rule}", checkpoint=checkpoint),
            pattern,
        )


DRIFT = """
import pytest_wmrobust.tasks

pytest_wmrobust.tasks.frame_sha = lambda frame: "0" * 64  # as if this install rendered every frame differently
"""


def test_simulator_drift_stops_the_run_and_names_both_stacks(pytester, checkpoint):
    pytester.makeconftest(DRIFT)
    assert_usage_error(
        pytester,
        start(pytester, checkpoint=checkpoint),
        "*scene-drawer task set: 1 of 1 start frames render differently (first: scene-drawer-000); task "
        "set built with mujoco 4.0.1, dm_control 1.0.52, ogbench *; this install has mujoco *--wm-allow-drift*",
    )


def test_allowed_drift_is_recorded_and_the_gate_refuses_it(pytester, checkpoint, run_follows_report):
    pytester.makeconftest(DRIFT)
    result = start(pytester, "--wm-allow-drift", "--wm-report=out", "--wm-cache=drift-cache", checkpoint=checkpoint)
    report = json.loads((pytester.path / "out" / "report.json").read_text())
    run_follows_report(result, report)
    result.stdout.fnmatch_lines(["*SIMULATOR DRIFT (--wm-allow-drift): 1 of 1 start frames render differently*"])
    assert report["simulator_drift"]["tasks"] == ["scene-drawer-000"]
    (pytester.path / "conftest.py").unlink()  # this install renders as the task set says again
    gated = start(pytester, "--wm-compare=out/report.json", checkpoint=checkpoint)
    assert_usage_error(pytester, gated, "*the baseline ran with simulator drift*")
