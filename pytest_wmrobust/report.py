"""The run report's model: ``build_report`` assembles the JSON-ready, versioned ``report.json`` from the results.

Schema: see ``docs/report-schema.md``. The renderings live apart, each reading only this model:
``report_text`` (the terminal and the tables the others share), ``report_markdown``, ``report_html``,
``report_figures`` (matplotlib); ``report_files`` writes them as one set.
"""

from __future__ import annotations

import datetime as dt
from importlib import metadata
from typing import TYPE_CHECKING

from . import stages
from .registry import CONDITIONS

if TYPE_CHECKING:
    from .collector import Collector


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


def build_report(collector: Collector) -> dict:
    """The report model: run identity, thresholds, per-condition stages (per task and aggregate), checks."""
    state = collector.state
    settings = state.settings
    models = list(settings.models)
    results = collector.results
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
        "interrupted": collector.interrupted,
        "created": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "suite": settings.suite,
        "model": {"spec": settings.wm, "digest": collector.run.get("model_digest")},
        "env": settings.env,
        "taskset": {"version": collector.run.get("taskset_version"), "tasks": settings.tasks},
        "seed": settings.seed,
        "planner": collector.run.get("planner"),
        "profile": settings.profile,
        "render": settings.render,
        "d_step": collector.run.get("d_step"),
        "packages": _versions(),
        "numerics": collector.run.get("numerics"),
        "simulator_drift": state.drift,
        "measures": {
            "distance": collector.run.get("distance"),
            "d_step": "median over the whole task set (whatever --wm-tasks picks) of the clean one-step change "
            "d(E(f_t), E(f_t+frameskip)) along the pre-rolls; Stage 1 values are in its units",
            "residual": "Stage 2 is the mean over tasks of the per-task ratio D5/Dcontext (residual_median: their "
            "median); tasks whose context did not shift have no ratio, and when no task's context "
            "shifted Stage 2 is 0 (nothing entered to persist)",
        },
        "models": {
            m: {k: r.get(k) for k in ("model_digest", "planner", "d_step", "distance")}
            for m, r in collector.runs.items()
        },
        "thresholds": {
            "source": state.thresholds.source,
            "values": {
                k: state.thresholds.resolved([results[k]["condition"]["name"]], results[k]["model"] or settings.wm)[
                    results[k]["condition"]["name"]
                ]
                for k in ordered
            },
        },
        "clean_runs": dict(collector.episodes["clean"]),
        "degraded_runs": dict(collector.episodes["degraded"]),
        "conditions": {k: results[k] for k in ordered},
        "checks": sorted(collector.checks, key=lambda c: c["test"]),
        "frames": {
            key: {"task": f["task"], "why": f["why"], "file": frames_file(key)}
            for key, f in sorted(collector.frames.items())
        },
        "fuzz": sorted(collector.findings.get("fuzz", []), key=lambda f: f["test"]),
        "directional": sorted(collector.findings.get("directional", []), key=lambda f: f["test"]),
        "frontier": _frontier_order(collector.findings.get("frontier", [])),
        "recovery": sorted(collector.findings.get("recovery", []), key=lambda r: condition_order(r["condition"])),
        "transitions": {
            m: stages.transitions(
                {results[k]["condition"]["name"]: results[k] for k in ordered if results[k]["model"] == m}
            )
            for m in models
            if any(results[k]["model"] == m for k in ordered)
        },
        "gate": None
        if state.gate is None
        else {
            "baseline": str(settings.compare),
            "error": collector.gate_error,
            "comparisons": [
                {
                    "condition": c.condition,
                    "rule": str(c.rule),
                    "baseline": c.baseline,
                    "current": c.current,
                    "regressed": c.regressed,
                }
                for c in collector.comparisons
            ],
        },
    }
    extensions: dict = {}
    for added in collector.config.hook.pytest_wmrobust_report(config=collector.config, report=report):
        extensions |= added or {}
    if extensions:
        report["extensions"] = extensions
    return report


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
