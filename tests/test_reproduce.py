"""A committed report reproduces on this install: two of its tasks, rerun at its own settings, agree to 1e-6.

CI runs this on a fresh machine with ``requirements.lock``: if an upstream release or a code change moved a
committed number, this fails and names the number. The rerun uses the report's precision; a bf16 report is
reproduced on a CPU of its kind (bf16 kernels without AMX may sum in another order).
"""

import json
import math
from pathlib import Path

import pytest

from pytest_wmrobust import stack

pytestmark = pytest.mark.slow

REPORT = Path(__file__).resolve().parents[1] / "docs" / "example-report" / "report.json"
TASKS = (0, 3)
CONDITIONS = ("transient_occlusion", "delay_5")


def differences(old, new, where=""):
    """Every leaf where ``new`` differs from ``old`` by more than 1e-6 (timings excluded)."""
    if isinstance(old, dict) and isinstance(new, dict):
        if set(old) != set(new):
            return [f"{where}: keys {sorted(set(old) ^ set(new))}"]
        return [d for k in old if k != "plan_seconds" for d in differences(old[k], new[k], f"{where}.{k}")]
    if isinstance(old, float) or isinstance(new, float):
        same = (
            (math.isnan(old) and math.isnan(new)) if old != old or new != new else math.isclose(old, new, abs_tol=1e-6)
        )
        return [] if same else [f"{where}: committed {old!r}, now {new!r}"]
    return [] if old == new else [f"{where}: committed {old!r}, now {new!r}"]


def test_the_committed_example_report_reproduces(pytester, run_follows_report):
    committed = json.loads(REPORT.read_text())
    precision = committed["numerics"]["precision"]
    stack_now = stack.numerics("cpu", precision)
    assert committed["numerics"] == stack_now, "this install is not the stack of requirements.lock"
    result = pytester.runpytest_subprocess(
        "-p",
        "no:cacheprovider",
        "--wm=dinowm",
        "--suite=sensing",
        f"--wm-profile={committed['profile']}",
        f"--wm-seed={committed['seed']}",
        f"--wm-precision={precision}",
        f"--wm-tasks={','.join(map(str, TASKS))}",
        f"--wm-conditions={','.join(CONDITIONS)}",
        "--wm-report=out",
    )
    new = json.loads((pytester.path / "out" / "report.json").read_text())
    run_follows_report(result, new)
    assert new["numerics"] == committed["numerics"] and new["taskset"]["version"] == committed["taskset"]["version"]
    found = differences(committed["d_step"], new["d_step"], "d_step")  # whole task set: the subset does not matter
    for name in CONDITIONS:
        old_rows = {row["task"]: row for row in committed["conditions"][name]["per_task"]}
        rows = new["conditions"][name]["per_task"]
        assert len(rows) == len(TASKS)
        for row in rows:
            found += differences(old_rows[row["task"]], row, f"{name}.{row['task']}")
    assert not found, "\n".join(found)
