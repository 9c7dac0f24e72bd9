"""The release gate: compare this run's stage results with a baseline report, per condition and metric.

    pytest --wm=dinowm --suite=sensing --wm-compare shipped.json \
        --wm-compare-fail "residual=0.05,same_top_fraction=0.1,sr_degraded=10%"

A rule ``metric=LIMIT`` fails the run when the metric worsens by more than LIMIT
(absolute), ``metric=LIMIT%`` by more than LIMIT percent of the baseline value.
"Worse" is up for shifts and ranks, down for same-top and success; a NaN on
either side is a regression. Runs on other tasks, settings or numeric stacks
are refused unless ``--wm-compare-force``; a model, condition or metric on one
side only is listed, and a gate with nothing to compare is an error, not a pass.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

# metric -> (stage section in the report, key, direction in which it gets worse)
METRICS: dict[str, tuple[str, str, str]] = {
    "d_repr": ("internal", "d_repr", "up"),
    "residual": ("internal", "residual", "up"),
    "median_rank": ("internal", "median_rank", "up"),
    "median_regret": ("internal", "median_regret", "up"),
    "same_top_fraction": ("internal", "same_top_fraction", "down"),
    "sr_degraded": ("outcome", "sr_degraded", "down"),
    "dsr": ("outcome", "dsr", "down"),
}
DEFAULT_RULES = "residual=0.1,same_top_fraction=0.1,sr_degraded=0.1"
IDENTITY = ("env", "seed", "planner", "taskset", "numerics")  # what must match for numbers to be comparable


class GateError(ValueError):
    """A bad rule, an unreadable baseline, or a baseline from other settings."""


@dataclass(frozen=True)
class Rule:
    metric: str
    limit: float
    relative: bool

    def allowed(self, baseline: float) -> float:
        return abs(baseline) * self.limit / 100 if self.relative else self.limit

    def __str__(self) -> str:
        return f"{self.metric}={self.limit:g}{'%' if self.relative else ''}"


def parse_rules(text: str) -> list[Rule]:
    """``"residual=0.05,sr_degraded=10%"`` -> rules; ``GateError`` naming a bad part."""
    rules = []
    for part in filter(None, (p.strip() for p in text.split(","))):
        metric, sep, value = part.partition("=")
        if not sep or metric.strip() not in METRICS:
            raise GateError(
                f"--wm-compare-fail: bad rule {part!r}; write metric=LIMIT or metric=LIMIT% with metric one of "
                f"{', '.join(METRICS)}"
            )
        relative = value.strip().endswith("%")
        try:
            limit = float(value.strip().rstrip("%"))
        except ValueError:
            raise GateError(f"--wm-compare-fail: limit {value!r} of {metric.strip()} is not a number") from None
        if not math.isfinite(limit):
            raise GateError(
                f"--wm-compare-fail: limit of {metric.strip()} must be a finite number >= 0, got {value.strip()}"
            )
        if limit < 0:
            raise GateError(f"--wm-compare-fail: limit of {metric.strip()} must be >= 0, got {limit:g}")
        rules.append(Rule(metric.strip(), limit, relative))
    if not rules:
        raise GateError("--wm-compare-fail: no rules given")
    return rules


def load_baseline(path: Path) -> dict:
    """The baseline report at ``path``, checked to hold each field the gate reads; ``GateError`` names the first gap."""
    from .report import SCHEMA, SCHEMA_VERSION

    try:
        report = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise GateError(f"--wm-compare {path}: cannot read a report ({type(err).__name__}: {err})") from None
    if not isinstance(report, dict):
        raise GateError(f"--wm-compare {path}: a report is a JSON object, this file holds a {type(report).__name__}")
    if report.get("schema") != SCHEMA or report.get("version") != SCHEMA_VERSION:
        raise GateError(
            f"--wm-compare {path}: not a {SCHEMA} v{SCHEMA_VERSION} report "
            f"(schema {report.get('schema')!r}, version {report.get('version')!r})"
        )
    for key in ("taskset", "conditions"):
        if not isinstance(report.get(key), dict):
            raise GateError(f"--wm-compare {path}: {key!r} must be an object, found {report.get(key)!r}")
    for name, res in report["conditions"].items():
        stages = res.get("stages") if isinstance(res, dict) else None
        for metric, (section, key, _) in METRICS.items():
            block = stages.get(section) if isinstance(stages, dict) else None
            value = block.get(key) if isinstance(block, dict) else None
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise GateError(
                    f"--wm-compare {path}: conditions.{name}.stages.{section}.{key} ({metric}) must be a "
                    f"number, found {value!r}"
                )
    return report


def mismatches(current: dict, baseline: dict, short: Callable[[object], str] = repr) -> list[str]:
    """Settings that differ between two reports (each makes the comparison meaningless), and simulator drift.

    The one identity check: run before planning on what is known then (``preflight.baseline_identity``)
    and after it on the whole report.
    """
    out = [
        f"{key}: baseline {short(baseline.get(key))}, this run {short(current.get(key))}"
        for key in IDENTITY
        if current.get(key) != baseline.get(key)
    ]
    for side, report in (("the baseline", baseline), ("this run", current)):
        if report.get("simulator_drift"):
            out.append(f"{side} ran with simulator drift ({report['simulator_drift'].get('summary', 'recorded')})")
    return out


def one_sided(current: dict, baseline: dict) -> list[str]:
    """Models and conditions that only one of the two reports holds (not compared, but said)."""
    out = []
    for label, items in (
        ("model", lambda r: set((r.get("models") or {}).keys())),
        ("condition", lambda r: set(r["conditions"])),
    ):
        cur, base = items(current), items(baseline)
        if base - cur:
            out.append(f"{label}(s) only in the baseline: {', '.join(sorted(base - cur))}")
        if cur - base:
            out.append(f"{label}(s) only in this run: {', '.join(sorted(cur - base))}")
    return out


@dataclass(frozen=True)
class Comparison:
    condition: str
    rule: Rule
    baseline: float
    current: float

    @property
    def worsening(self) -> float:
        direction = METRICS[self.rule.metric][2]
        return self.current - self.baseline if direction == "up" else self.baseline - self.current

    @property
    def regressed(self) -> bool:
        """Worse by more than allowed; a NaN on either side (a metric that could not be measured) always is."""
        if not (math.isfinite(self.baseline) and math.isfinite(self.current)):
            return not (self.baseline == self.current and math.isinf(self.current))
        return self.worsening > self.rule.allowed(self.baseline) + 1e-12


def compare(current: dict, baseline: dict, rules: list[Rule]) -> list[Comparison]:
    """Every rule on every condition present in both reports; ``GateError`` when none is."""
    out = []
    for condition, res in current["conditions"].items():
        base = baseline["conditions"].get(condition)
        if base is None:
            continue
        for rule in rules:
            section, key, _ = METRICS[rule.metric]
            if base["stages"].get(section) is None and res["stages"].get(section) is None:
                continue  # a stage neither run measured (recorded episodes have no Stage 4): nothing to compare
            out.append(
                Comparison(
                    condition,
                    rule,
                    _number((base["stages"].get(section) or {}).get(key)),
                    _number((res["stages"].get(section) or {}).get(key)),
                )
            )
    if not out:
        gaps = "; ".join(one_sided(current, baseline)) or "neither report holds a condition"
        raise GateError(f"release gate: nothing to compare ({gaps}); a gate that compares nothing cannot pass")
    return out


def _number(value: object) -> float:
    """A metric as a float; a missing or null value (not measured) is NaN, which the gate counts as a regression."""
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else math.nan


def table(rows: list[Comparison], baseline_path: Path | str, notes: Sequence[str] = ()) -> str:
    """The gate's verdict per condition and metric, then what was not compared, then the count."""
    from .report_text import text_table

    body = [
        [
            r.condition,
            r.rule.metric,
            f"{r.baseline:.4g}",
            f"{r.current:.4g}",
            f"{r.worsening:+.4g}",
            f"{r.rule.allowed(r.baseline):.4g}",
            "REGRESSED" if r.regressed else "ok",
        ]
        for r in rows
    ]
    failed = sum(r.regressed for r in rows)
    summary = f"release gate against {baseline_path}: {failed} regression(s) in {len(rows)} comparisons"
    head = ["condition", "metric", "baseline", "this run", "worse by", "allowed", "verdict"]
    return "\n".join([*text_table(head, body), *(f"not compared: {n}" for n in notes), summary])
