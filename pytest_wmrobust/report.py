"""The run report's model: ``build_report`` assembles the JSON-ready, versioned ``report.json`` from the results.

Schema: see ``docs/report-schema.md``. The renderings live apart, each reading only this model:
``report_text`` (the terminal and the tables the others share), ``report_markdown``, ``report_html``,
``report_figures`` (matplotlib); ``report_files`` writes them as one set.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass
from importlib import metadata
from typing import TYPE_CHECKING

from . import stages
from .registry import CONDITIONS

if TYPE_CHECKING:
    from .settings import RunSettings
    from .thresholds import Thresholds


def condition_order(name: str) -> tuple[int, str]:
    """Sort key of a condition name: Table 1's order for the ten, then any other by name."""
    return (CONDITIONS.index(name), "") if name in CONDITIONS else (len(CONDITIONS), name)


SCHEMA = "pytest-wmrobust/report"


SCHEMA_VERSION = 1


PACKAGES = ("pytest-wmrobust", "torch", "mujoco", "ogbench", "numpy", "pytest", "pytest-xdist", "hypothesis")


def _versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


@dataclass(frozen=True)
class Gathered:
    """What a report is built from, as plain values: what the collector gathered from the tests and workers."""

    settings: RunSettings
    thresholds: Thresholds
    drift: dict | None  # the start-frame drift record of --wm-allow-drift, or None
    results: dict[str, dict]  # condition key -> its stage results (``ConditionResult.to_dict``)
    checks: list[dict]
    frames: dict[str, dict]  # condition key -> its worst task's first-call window (task, why, picture)
    findings: dict[str, list[dict]]  # fuzz failures, directional reversals, breaking points, recovery
    runs: dict[str, dict]  # model -> run fields (digest, planner, d_step, numerics, ...)
    episodes: dict[str, dict]  # run-cache kind -> episodes computed, reused, rejected
    interrupted: bool
    gate: dict | None  # baseline, error, comparisons (None without --wm-compare)

    @property
    def run(self) -> dict:
        """The primary model's run fields."""
        return self.runs.get(self.settings.wm, next(iter(self.runs.values()), {}))


def build_report(gathered: Gathered) -> dict:
    """The report model: run identity, thresholds, per-condition stages (per task and aggregate), checks."""
    settings = gathered.settings
    models = list(settings.models)
    results = gathered.results
    ordered = sorted(
        results,
        key=lambda k: (
            models.index(results[k]["model"]) if results[k]["model"] in models else 0,
            condition_order(results[k]["condition"]["name"]),
        ),
    )
    report = {
        "schema": SCHEMA,
        "version": SCHEMA_VERSION,
        "interrupted": gathered.interrupted,
        "created": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "suite": settings.suite,
        "model": {"spec": settings.wm, "digest": gathered.run.get("model_digest")},
        "env": settings.env,
        "taskset": {"version": gathered.run.get("taskset_version"), "tasks": settings.tasks},
        "seed": settings.seed,
        "planner": gathered.run.get("planner"),
        "profile": settings.profile,
        "render": settings.render,
        "d_step": gathered.run.get("d_step"),
        "packages": _versions(),
        "numerics": gathered.run.get("numerics"),
        "simulator_drift": gathered.drift,
        "recorded": gathered.run.get("recorded"),
        "measures": {
            "distance": gathered.run.get("distance"),
            "d_step": (
                "median over every recorded episode"
                if gathered.run.get("recorded")
                else "median over the whole task set"
            )
            + " (whatever --wm-tasks picks) of the clean one-step change "
            "d(E(f_t), E(f_t+frameskip)) along the pre-rolls; Stage 1 values are in its units",
            "residual": "Stage 2 is the mean over tasks of the per-task ratio D5/Dcontext (residual_median: their "
            "median); tasks whose context did not shift have no ratio, and when no task's context "
            "shifted Stage 2 is 0 (nothing entered to persist)",
        },
        "models": {
            m: {k: r.get(k) for k in ("model_digest", "planner", "d_step", "distance")}
            for m, r in gathered.runs.items()
        },
        "thresholds": {
            "source": gathered.thresholds.source,
            "values": {
                k: gathered.thresholds.resolved([results[k]["condition"]["name"]], results[k]["model"] or settings.wm)[
                    results[k]["condition"]["name"]
                ]
                for k in ordered
            },
        },
        "clean_runs": dict(gathered.episodes["clean"]),
        "degraded_runs": dict(gathered.episodes["degraded"]),
        "conditions": {k: results[k] for k in ordered},
        "checks": sorted(gathered.checks, key=lambda c: c["test"]),
        "frames": {
            key: {"task": f["task"], "why": f["why"], "file": frames_file(key)}
            for key, f in sorted(gathered.frames.items())
        },
        "fuzz": sorted(gathered.findings.get("fuzz", []), key=lambda f: f["test"]),
        "directional": sorted(gathered.findings.get("directional", []), key=lambda f: f["test"]),
        "frontier": _frontier_order(gathered.findings.get("frontier", [])),
        "recovery": sorted(gathered.findings.get("recovery", []), key=lambda r: condition_order(r["condition"])),
        "calibration": _calibration_order(gathered.findings.get("calibration", [])),
        "transitions": {
            m: stages.transitions(
                {results[k]["condition"]["name"]: results[k] for k in ordered if results[k]["model"] == m}
            )
            for m in models
            if any(results[k]["model"] == m and results[k]["stages"]["outcome"] is not None for k in ordered)
        },
        "gate": gathered.gate,
    }
    return report


def _calibration_order(found: list[dict]) -> list[dict]:
    from .calibration import STAGES

    return sorted(found, key=lambda r: list(STAGES).index(r["stage"]))


def _frontier_order(found: list[dict]) -> list[dict]:
    stages = ("representation", "prediction", "planning")
    return sorted(found, key=lambda f: (condition_order(f["condition"]), stages.index(f["stage"])))


def outcome_of(check: dict) -> str:
    """A check record's ``passed`` / ``failed`` / ``undecidable`` (older reports without it: from ``passed``)."""
    return check.get("outcome") or ("passed" if check["passed"] else "failed")


def failed_checks(report: dict) -> dict[str, list[str]]:
    """Per condition key, its failed checks, then its undecidable ones marked ``(undecidable)``."""
    failed: dict[str, list[str]] = {}
    for check in sorted(report["checks"], key=lambda c: outcome_of(c) == "undecidable"):
        outcome = outcome_of(check)
        if outcome != "passed":
            name = check["check"] + (" (undecidable)" if outcome == "undecidable" else "")
            failed.setdefault(check.get("key", check["condition"]), []).append(name)
    return failed


def check_counts(report: dict) -> str:
    """``12 passed, 3 failed, 10 undecidable (...)``: the checks' verdicts, the undecidable ones' remedy once."""
    outcomes = [outcome_of(c) for c in report["checks"]]
    text = ", ".join(f"{outcomes.count(o)} {o}" for o in ("passed", "failed", "undecidable") if o in outcomes)
    reasons = sorted({c["undecidable"].split("; ")[-1] for c in report["checks"] if outcome_of(c) == "undecidable"})
    return f"checks: {text}" + (f" (undecidable: {'; '.join(reasons)})" if reasons else "")


def frames_file(key: str) -> str:
    """The PNG beside the report holding condition ``key``'s worst-task window (``dinowm/low_light`` -> a file name)."""
    return f"frames-{key.replace('/', '-')}.jpg"
