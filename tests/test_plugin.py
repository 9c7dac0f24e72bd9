"""The plugin through real pytest runs (pytester): options, inertness, usage errors."""

import importlib

import pytest

from pytest_wmrobust import registry


def test_help_lists_the_option_group(pytester):
    result = pytester.runpytest("--help")
    result.stdout.fnmatch_lines(
        ["world-model sensing robustness (pytest-wmrobust):", "*--wm=MODEL*", "*--suite=NAME*", "*--wm-seed=N*"]
    )
    result.stdout.fnmatch_lines(["*wm_seed (string):*default for --wm-seed*"])


def test_inert_without_wm(pytester):
    """No heavy imports, no files, no warnings: a plain run behaves as if the plugin were absent."""
    pytester.makepyfile(
        test_plain="""
        import sys

        def test_nothing_heavy_was_imported(pytestconfig):
            assert pytestconfig.pluginmanager.has_plugin("wmrobust")
            heavy = {"numpy", "torch", "mujoco", "cv2", "scipy"} & set(sys.modules)
            assert not heavy, heavy
        """
    )
    pytester.runpytest_subprocess("-p", "no:cacheprovider", "-p", "no:wmrobust", "-W", "error")
    files_without = {p.name for p in pytester.path.iterdir()}
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-W", "error")
    result.assert_outcomes(passed=1)
    assert "warning" not in result.stdout.str().lower()
    assert {p.name for p in pytester.path.iterdir()} - files_without <= {"runpytest-1"}  # pytester's own folder


@pytest.mark.parametrize(
    "args, message",
    [
        (
            ["--wm=nosuchmodel"],
            "*--wm: unknown world model 'nosuchmodel'; allowed: dinowm, lewm, or 'package.module:factory'*",
        ),
        (["--wm=dinowm", "--suite=nosuchsuite"], "*--suite: unknown suite 'nosuchsuite'; allowed: *"),
        (["--wm=dinowm", "--wm-seed=minus"], "*--wm-seed: seed must be a non-negative integer, got 'minus'*"),
        (["--suite=sensing"], "*--suite=sensing needs --wm to name the world model under test*"),
        (["--wm=dinowm,dinowm"], "*--wm: --wm=dinowm,dinowm: a model is named twice*"),
        (["--wm=dinowm", "--wm-tasks=3,3"], "*--wm-tasks: --wm-tasks '3,3' names a task twice*"),
        (
            ["--wm=dinowm", "--wm-tasks=3,50"],
            "*--wm-tasks: task number(s) [[]50[]] out of range; the scene-drawer set has 0..49*",
        ),
        (["--wm=dinowm,lewm", "--wm-checkpoint=x.pt"], "*--wm-checkpoint names one model's weights*"),
        (
            ["--wm=dinowm", "--wm-fuzz-profile=slow"],
            "*--wm-fuzz-profile: unknown fuzz profile 'slow'; allowed: quick, thorough*",
        ),
        (
            ["--wm=dinowm", "--wm-precision=fp16"],
            "*--wm-precision: unknown precision 'fp16'; allowed: auto, fp32, bf16*",
        ),
    ],
)
def test_bad_values_are_usage_errors(pytester, args, message):
    result = pytester.runpytest(*args)
    assert result.ret == pytest.ExitCode.USAGE_ERROR
    result.stderr.fnmatch_lines([message])


SHOW_SETTINGS = """
from pytest_wmrobust.settings import SETTINGS

def test_show(pytestconfig):
    print("SETTINGS", pytestconfig.stash[SETTINGS])
"""


@pytest.mark.slow  # an active run loads its model and renders its start frames at start
def test_ini_twins_and_command_line_precedence(pytester):
    pytester.makeini("[pytest]\nwm = lewm\nwm_env = cube\nwm_seed = 7\n")
    pytester.makepyfile(test_show=SHOW_SETTINGS)
    pytester.runpytest_subprocess("-s").stdout.fnmatch_lines(["*SETTINGS RunSettings(wm='lewm', suite=None, seed=7,*"])
    pytester.runpytest_subprocess("-s", "--wm-seed=3", "--wm=dinowm", "--wm-env=scene-drawer").stdout.fnmatch_lines(
        ["*SETTINGS RunSettings(wm='dinowm', suite=None, seed=3,*"]
    )


def test_bad_ini_value_names_the_ini_option(pytester):
    pytester.makeini("[pytest]\nwm = dinowm\nwm_seed = seven\n")
    result = pytester.runpytest()
    assert result.ret == pytest.ExitCode.USAGE_ERROR
    result.stderr.fnmatch_lines(["*ini option 'wm_seed': seed must be a non-negative integer, got 'seven'*"])


@pytest.mark.slow
def test_user_model_factory_path_is_accepted(pytester):
    """``--wm=module:factory`` calls the user's factory with the run's env, checkpoint and device."""
    pytester.makepyfile(
        test_show=SHOW_SETTINGS,
        mymodels="""
from pytest_wmrobust.wm import load_model

def build(env, checkpoint, device):
    print(f"BUILD env={env} checkpoint={checkpoint} device={device}")
    return load_model("lewm", env, checkpoint, device)
""",
    )
    pytester.syspathinsert()
    result = pytester.runpytest_subprocess("-s", "--wm=mymodels:build", "--wm-env=cube")
    result.stdout.fnmatch_lines(["BUILD env=cube checkpoint=None device=cpu", "*wm='mymodels:build'*", "*1 passed*"])


def test_builtin_model_names_resolve_to_the_packages_loaders():
    """What ``--wm=dinowm`` / ``--wm=lewm`` load: each name's ``module:factory`` is that model package's ``load``."""
    from pytest_wmrobust.models import dinowm, lewm

    loaders = {}
    for name in registry.BUILTIN_MODELS:
        module, _, factory = registry.model_factory(name).partition(":")
        loaders[name] = getattr(importlib.import_module(module), factory)
    assert loaders == {"dinowm": dinowm.load, "lewm": lewm.load}
