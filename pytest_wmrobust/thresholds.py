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

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

DEFAULTS: dict[str, float] = {
    "repr_max": 5.0,  # Stage 1: D_repr (in units of the model's clean one-step change) must stay below
    "residual_max": 0.5,  # Stage 2: D5 / Dcontext must stay below: at most half the context shift persists
    "same_top_min": 0.5,  # Stage 3: fraction of tasks whose clean winner stays rank 1 must reach
    "dsr_lower_min": -0.25,  # Stage 4: lower end of the dSR 95% Tango interval must stay above
    "recovery_min": 0.5,  # recovery: fraction of pairs where restoring the latest entry moves the plan toward clean
}
DOC = {
    "repr_max": "Stage 1: D_repr < repr_max",
    "residual_max": "Stage 2: D5/Dcontext < residual_max",
    "same_top_min": "Stage 3: same-top fraction >= same_top_min",
    "dsr_lower_min": "Stage 4: lower bound of the dSR 95% interval > dsr_lower_min",
    "recovery_min": "recovery: fraction of pairs moving toward the clean plan >= recovery_min",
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
        for table in (model_table.get("conditions", {}).get(condition, {}), model_table,
                      self.table.get("conditions", {}).get(condition, {}), self.table):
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


def _check(table: dict, where: str, path: Path, level: str) -> None:
    allowed = set(DEFAULTS) | ({"conditions"} if level != "condition" else set()) | ({"models", "fuzz"} if level == "file" else set())
    for key, value in table.items():
        if key not in allowed:
            raise ThresholdError(f"{path}: unknown key {where}{key!r}; allowed here: {', '.join(sorted(allowed))}")
        if key == "fuzz":
            _check_examples(value, f"{where}fuzz", path)
        elif key == "conditions":
            from .degradations import CONDITIONS

            for name, sub in value.items():
                if name not in CONDITIONS:
                    raise ThresholdError(f"{path}: unknown condition {where}conditions.{name}; allowed: {', '.join(CONDITIONS)}")
                if not isinstance(sub, dict):
                    raise ThresholdError(f"{path}: {where}conditions.{name} must be a table")
                _check(sub, f"{where}conditions.{name}.", path, "condition")
        elif key == "models":
            for name, sub in value.items():
                if not isinstance(sub, dict):
                    raise ThresholdError(f"{path}: {where}models.{name} must be a table")
                _check(sub, f"{where}models.{name}.", path, "model")
        elif isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ThresholdError(f"{path}: {where}{key} = {value!r} must be a number ({DOC[key]})")


def _check_examples(table: Any, where: str, path: Path) -> None:
    if not isinstance(table, dict) or set(table) - {"examples"}:
        raise ThresholdError(f"{path}: {where} must be a table with one key, examples")
    from . import degradations

    for i, ex in enumerate(table.get("examples", [])):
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


def load(rootdir: Path) -> Thresholds:
    """The run's thresholds: ``wmrobust.toml`` or ``[tool.wmrobust]`` of ``pyproject.toml`` in ``rootdir``."""
    for path, inner in ((rootdir / "wmrobust.toml", False), (rootdir / "pyproject.toml", True)):
        if not path.is_file():
            continue
        try:
            data = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as err:
            raise ThresholdError(f"{path}: not valid TOML: {err}") from None
        table = data.get("tool", {}).get("wmrobust") if inner else data
        if table is None:
            continue
        _check(table, "tool.wmrobust." if inner else "", path, "file")
        return Thresholds(table, str(path))
    return Thresholds({}, "shipped defaults")
