"""Stage thresholds: shipped defaults, overridden by the user's own file, per condition and per model.

Read from ``[tool.wmrobust]`` in the run's ``pyproject.toml`` or from a
``wmrobust.toml`` (same keys at top level) in the rootdir:

    [tool.wmrobust]
    residual_max = 0.5                  # every condition, every model
    [tool.wmrobust.conditions.delay_10]
    residual_max = 1.0                  # one condition
    [tool.wmrobust.models.dinowm.conditions.delay_10]
    same_top_min = 0.1                  # one model and condition

Most specific wins: model+condition, model, condition, file-wide, shipped default.

The same table keeps fuzzing failures as explicit examples, rerun first by
``--suite=fuzz`` (each: a condition, a task number and parameters):

    [tool.wmrobust.fuzz]
    examples = [{condition = "low_light", task = 1, gain = 0.299}]
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

# The per-task Stage 3 default, from --suite=calibrate on the shipped models (paper planner, bf16, 50 tasks each):
# under the window one env step older the clean winner's regret exceeds 0.25 on 0/50 tasks (DINO-WM scene-drawer,
# largest 0.195), 1/50 (LeWM cube, 0.532; next 0.228) and 0/50 (DINO-WM cube, 0.213): clean noise fails it on at
# most 5% of tasks for every shipped model (0.22 would be the least such value; 0.1 fails 26% of LeWM's tasks).
REGRET_MAX = 0.25
DEFAULTS: dict[str, float] = {
    "repr_max": 5.0,  # Stage 1: D_repr (in units of the model's clean one-step change) must stay below
    "residual_max": 0.5,  # Stage 2: D5 / Dcontext must stay below: at most half the context shift persists
    "same_top_min": 0.5,  # Stage 3: fraction of tasks whose clean winner stays rank 1 must reach
    "regret_max": REGRET_MAX,  # Stage 3 per task (fuzz, frontier): the clean winner's regret must stay at most
    "dsr_lower_min": -0.25,  # Stage 4: lower end of the dSR 95% Tango interval must stay above
    "recovery_min": 0.5,  # recovery: fraction of pairs where restoring the latest entry moves the plan toward clean
}
DOC = {
    "repr_max": "Stage 1: D_repr < repr_max",
    "residual_max": "Stage 2: D5/Dcontext < residual_max",
    "same_top_min": "Stage 3: same-top fraction >= same_top_min",
    "regret_max": "Stage 3 per task (fuzz, frontier): clean-winner regret <= regret_max",
    "dsr_lower_min": "Stage 4: lower bound of the dSR 95% interval > dsr_lower_min",
    "recovery_min": "recovery: fraction of pairs moving toward the clean plan >= recovery_min",
}


# The values each threshold may take (a threshold outside them could never be met, or always would be).
RANGES: dict[str, tuple[float, float, str]] = {
    "repr_max": (0.0, math.inf, "a number > 0"),
    "residual_max": (0.0, math.inf, "a number > 0"),
    "same_top_min": (0.0, 1.0, "a fraction in [0, 1]"),
    "regret_max": (0.0, math.inf, "a number >= 0"),
    "dsr_lower_min": (-1.0, 1.0, "a number in [-1, 1]"),
    "recovery_min": (0.0, 1.0, "a fraction in [0, 1]"),
}


class ThresholdError(ValueError):
    """The threshold file is malformed: says which file, where and what is allowed."""


@dataclass(frozen=True)
class Thresholds:
    """Resolved thresholds of a run and where they came from."""

    table: dict[str, Any]
    source: str  # the file read, or "shipped defaults"

    def get(self, key: str, condition: str, model: str) -> float:
        """The threshold ``key`` for ``condition`` under ``model``, most specific first."""
        model_table = self.table.get("models", {}).get(model, {})
        for table in (
            model_table.get("conditions", {}).get(condition, {}),
            model_table,
            self.table.get("conditions", {}).get(condition, {}),
            self.table,
        ):
            if key in table:
                return float(table[key])
        return DEFAULTS[key]

    @property
    def examples(self) -> list[dict[str, Any]]:
        """Kept fuzzing examples: ``{"condition": ..., "task": ..., **params}`` each."""
        return list(self.table.get("fuzz", {}).get("examples", []))

    def resolved(self, conditions: list[str], model: str) -> dict[str, dict[str, float]]:
        """Every threshold for every condition (for the report)."""
        return {c: {k: self.get(k, c, model) for k in DEFAULTS} for c in conditions}


def _check_value(key: str, value: Any, where: str, path: Path) -> None:
    low, high, allowed = RANGES[key]
    ok = not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)
    if ok and key in ("repr_max", "residual_max"):
        ok = value > low
    elif ok:
        ok = low <= value <= high
    if not ok:
        raise ThresholdError(f"{path}: {where}{key} = {value!r} must be {allowed} ({DOC[key]})")


def _check(table: Any, where: str, path: Path, level: str) -> None:
    if not isinstance(table, dict):
        raise ThresholdError(f"{path}: {where.rstrip('.') or 'the file'} must be a table, got {table!r}")
    allowed = (
        set(DEFAULTS)
        | ({"conditions"} if level != "condition" else set())
        | ({"models", "fuzz"} if level == "file" else set())
    )
    for key, value in table.items():
        if key not in allowed:
            raise ThresholdError(f"{path}: unknown key {where}{key!r}; allowed here: {', '.join(sorted(allowed))}")
        if key == "fuzz":
            _check_examples(value, f"{where}fuzz", path)
        elif key == "conditions":
            from .registry import conditions, is_condition

            if not isinstance(value, dict):
                raise ThresholdError(f"{path}: {where}conditions must be a table of condition names, got {value!r}")
            for name, sub in value.items():
                if not is_condition(name):
                    raise ThresholdError(
                        f"{path}: unknown condition {where}conditions.{name}; allowed: {', '.join(conditions())}, "
                        "or a 'package.module:ConditionClass' a run names"
                    )
                if not isinstance(sub, dict):
                    raise ThresholdError(f"{path}: {where}conditions.{name} must be a table")
                _check(sub, f"{where}conditions.{name}.", path, "condition")
        elif key == "models":
            from .registry import model_factory

            if not isinstance(value, dict):
                raise ThresholdError(f"{path}: {where}models must be a table of model names, got {value!r}")
            for name, sub in value.items():
                try:
                    model_factory(name)
                except ValueError as err:
                    raise ThresholdError(f"{path}: {where}models.{name}: {err}") from None
                if not isinstance(sub, dict):
                    raise ThresholdError(f"{path}: {where}models.{name} must be a table")
                _check(sub, f"{where}models.{name}.", path, "model")
        else:
            _check_value(key, value, where, path)


def _check_examples(table: Any, where: str, path: Path) -> None:
    if not isinstance(table, dict) or set(table) - {"examples"}:
        raise ThresholdError(f"{path}: {where} must be a table with one key, examples")
    from . import degradations

    examples = table.get("examples", [])
    if not isinstance(examples, list):
        raise ThresholdError(f"{path}: {where}.examples must be a list of tables, got {examples!r}")
    for i, ex in enumerate(examples):
        at = f"{path}: {where}.examples[{i}]"
        if not isinstance(ex, dict) or ex.get("condition") not in degradations.CONDITIONS:
            raise ThresholdError(f"{at} needs condition = one of {', '.join(degradations.CONDITIONS)}, got {ex!r}")
        task = ex.get("task")
        if isinstance(task, bool) or not isinstance(task, int) or task < 0:
            raise ThresholdError(f"{at}: task must be a task number (an integer >= 0), got {task!r}")
        try:
            degradations.make(ex["condition"], **{k: v for k, v in ex.items() if k not in ("condition", "task")})
        except ValueError as err:
            raise ThresholdError(f"{at}: {err}") from None


def _read(path: Path) -> dict:
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as err:
        raise ThresholdError(
            f"{path}: not UTF-8 text ({err.reason} at byte {err.start}); TOML files are UTF-8"
        ) from None
    except tomllib.TOMLDecodeError as err:
        raise ThresholdError(f"{path}: not valid TOML: {err}") from None


def load(start: Path) -> Thresholds:
    """The run's thresholds: the nearest ``wmrobust.toml`` or ``[tool.wmrobust]`` of ``pyproject.toml``.

    Searched from ``start`` (where pytest runs) upward, stopping at the first folder with a ``pyproject.toml``
    (the project's root), so the file found never depends on how other options were spelled.
    """
    for folder in (start, *start.parents):
        own, project = folder / "wmrobust.toml", folder / "pyproject.toml"
        if own.is_file():
            table = _read(own)
            _check(table, "", own, "file")
            return Thresholds(table, str(own))
        if project.is_file():
            tool = _read(project).get("tool", {})
            section = tool.get("wmrobust") if isinstance(tool, dict) else None
            if section is None:
                break
            _check(section, "tool.wmrobust.", project, "file")
            return Thresholds(section, str(project))
    return Thresholds({}, "shipped defaults")
