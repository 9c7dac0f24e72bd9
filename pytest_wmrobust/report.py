"""The run report: one result model (``report.json``, versioned) and its renderings.

``build_report`` assembles the JSON-ready model from the collected results;
``terminal_table``, ``markdown`` and ``html`` render it; ``write_reports``
writes all three atomically. Schema: see ``docs/report-schema.md``.
"""

from __future__ import annotations

import base64
import datetime as dt
import html as html_lib
import io
import json
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING

from . import stages
from .atomic import write_folder_atomic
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


def _failed(report: dict) -> dict[str, list[str]]:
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


def rows(report: dict) -> list[list[str]]:
    """Table rows: one per condition, headline numbers of each stage."""
    failed = _failed(report)
    out = []
    for name, res in report["conditions"].items():
        s, o = res["stages"]["internal"], res["stages"]["outcome"]
        out.append(
            [
                name,
                f"{s['d_repr']:.3f}",
                f"{s['residual']:.3f}",
                f"{s['median_rank']:g}",
                f"{s['worst_rank']}",
                f"{s['same_top']}/{s['n']}",
                f"{o['sr_clean']:.0%}->{o['sr_degraded']:.0%}",
                f"{o['dsr']:+.2f} [{o['ci_low']:+.2f},{o['ci_high']:+.2f}]",
                f"{o['down_flips']}/{o['up_flips']}",
                _exposure_cell(res.get("exposure", {})),
                ", ".join(failed.get(name, [])) or "-",
            ]
        )
    return out


HEADER = [
    "condition",
    "S1 D_repr",
    "S2 D5/Dctx",
    "S3 med.rank",
    "worst",
    "same-top",
    "S4 SR",
    "dSR [95% CI]",
    "down/up",
    "exposed (latest); subset SR",
    "failed checks",
]  # undecidable ones marked


def _exposure_cell(e: dict) -> str:
    """Temporal exposure: tasks exposed (latest entry stale) / tasks; exposed-subset success, clean -> degraded."""
    if not e or not e.get("kind"):
        return "-"
    sub = e["exposed_subset"]
    return (
        f"{e['tasks_exposed']} ({e['tasks_latest_exposed']})/{e['n']}; "
        f"{sub['clean_successes']}->{sub['degraded_successes']}/{sub['n']}"
    )


def terminal_table(report: dict) -> str:
    """Everything the run measured, as plain text: stage table, fuzz failures, breaking points."""
    lines: list[str] = []
    if report["conditions"]:
        lines += text_table(HEADER, rows(report))
    lines += _findings_text(report)
    clean, degraded = report["clean_runs"], report.get("degraded_runs") or {"computed": 0, "reused": 0}
    lines.append(
        f"model {report['model']['spec']} ({(report['model']['digest'] or '')[:12]}), env {report['env']}, "
        f"seed {report['seed']}, planner {report['planner']}, d_step {_fmt(report['d_step'])} (whole task set); "
        f"clean runs computed {clean['computed']}, reused {clean['reused']}; degraded runs computed "
        f"{degraded['computed']}, reused {degraded['reused']}"
        + (
            f"; {rejected} cache entries rejected and recomputed"
            if (rejected := clean.get("rejected", 0) + degraded.get("rejected", 0))
            else ""
        )
    )
    if report.get("measures", {}).get("distance"):
        lines.append(f"latent distance d: {report['measures']['distance']}; Stage 2 = mean of per-task D5/Dcontext")
    if report["checks"]:
        lines.append(check_counts(report))
    if report.get("simulator_drift"):
        lines.append(
            f"SIMULATOR DRIFT (--wm-allow-drift): {report['simulator_drift']['summary']}; "
            "this report is not comparable by the release gate"
        )
    return "\n".join(lines)


def _fmt(x: object) -> str:
    return "-" if x is None else f"{x:.3g}" if isinstance(x, float) else str(x)


def _params(params: dict) -> str:
    return ", ".join(f"{k}={_fmt(v)}" for k, v in params.items())


FRONTIER_HEADER = [
    "condition",
    "stage",
    "metric < or >= threshold",
    "breaks at",
    "last pass",
    "+/-",
    "paper",
    "margin",
    "evals",
]


def frontier_rows(report: dict) -> list[list[str]]:
    out = []
    for f in report["frontier"]:
        rule = f"{f['metric']} {'>=' if f['stage'] == 'planning' else '<'} {f['threshold']:g}"
        breaks = "never" if f["breaking_value"] is None else f"{f['param']}={_fmt(f['breaking_value'])}"
        out.append(
            [
                f["condition"],
                f["stage"],
                rule,
                breaks,
                _fmt(f["last_pass_value"]),
                _fmt(f["precision"]),
                _fmt(f["reference_value"]),
                "ok" if f["beyond_reference"] else "NONE",
                str(f["evaluations"]),
            ]
        )
    return out


def transition_lines(report: dict) -> list[str]:
    """Outcome transitions per model and family, with their denominators."""
    lines = []
    for model, families in report["transitions"].items():
        lines += _transition_lines(families, f"{model} " if len(report["transitions"]) > 1 else "")
    return lines


def _transition_lines(families: dict, prefix: str) -> list[str]:
    lines = []
    for family, t in families.items():
        lines.append(
            f"{prefix}{family}: {t['down_flips']} down-flips / {t['clean_successes']} clean successes and "
            f"{t['up_flips']} up-flips / {t['pairs'] - t['clean_successes']} clean failures over "
            f"{t['pairs']} task x condition pairs ({len(t['conditions'])} conditions); "
            f"terminal error +{stages.LARGE_ERROR_MM:g} mm or more in "
            f"{t['large_error_increases_among_clean_successes']} clean successes, "
            f"{t['down_flips_with_large_error']} of the down-flips among them"
        )
        occ = t.get("transient_occlusion")
        if occ:
            lines.append(
                f"  transient_occlusion: first plan clean in {occ['first_plan_clean']} tasks; down-flips "
                f"{occ['down_flips_first_plan_clean']} with a clean first plan, "
                f"{occ['down_flips_first_plan_occluded']} with an occluded one"
            )
    return lines


def recovery_lines(report: dict) -> list[str]:
    lines = []
    for r in report["recovery"]:
        s = r["summary"]
        who = f"{r['model']} " if len(report["models"]) > 1 else ""
        lines.append(
            f"{who}{r['condition']}: restored plan nearer the clean one in {s['toward_clean']}/{s['pairs']} pairs "
            f"({s['tasks']} tasks); median decrease of the distance to the clean plan: first action "
            f"{s['median_decrease_first_action']:+.1%}, whole sequence {s['median_decrease_sequence']:+.1%}"
        )
    return lines


TABLE2_HEADER = [
    "model",
    "condition",
    "Stage 1 repr.",
    "Stage 2 D5/Dctx",
    "median rank",
    "same-top",
    "success",
    "tasks",
]


def table2_rows(report: dict) -> list[list[str]]:
    """The paper's Table 2 layout: per model and condition, success over clean-solved tasks (exposed subset)."""
    out = []
    for res in report["conditions"].values():
        s, e = res["stages"]["internal"], res.get("exposure", {})
        o = res["stages"]["outcome"]
        wins = round(o["sr_degraded"] * o["n"])
        success = f"{wins}/{o['n']}"
        if e.get("kind"):
            sub = e["exposed_subset"]
            success += f" ({sub['degraded_successes']}/{sub['n']})"
        out.append(
            [
                res["model"],
                res["condition"]["name"],
                f"{s['d_repr']:.3g}",
                f"{s['residual']:.3g}",
                f"{s['median_rank']:g}",
                f"{s['same_top']}/{s['n']}",
                success,
                "clean-solved" if res.get("clean_solved_only") else "all",
            ]
        )
    return out


def wants_table2(report: dict) -> bool:
    return len(report["models"]) > 1 or any(r.get("clean_solved_only") for r in report["conditions"].values())


def text_table(header: list[str], body: list[list[str]], indent: str = "", rule: bool = True) -> list[str]:
    """Aligned columns, a rule under the header unless ``rule`` is False."""
    table = [header, *body]
    widths = [max(len(r[i]) for r in table) for i in range(len(header))]
    lines = [indent + "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in table]
    if rule:
        lines.insert(1, indent + "  ".join("-" * w for w in widths))
    return lines


def _findings_text(report: dict) -> list[str]:
    lines = []
    if report["conditions"] and wants_table2(report):
        lines += [
            "by model (the paper's Table 2 layout; Stage 1 normalised within each model; success: degraded "
            "successes / tasks (exposed subset)):",
            *text_table(TABLE2_HEADER, table2_rows(report), "  "),
        ]
    if report["transitions"]:
        lines += ["outcome transitions:", *("  " + t for t in transition_lines(report))]
    if report["recovery"]:
        lines += ["recovery counterfactual (latest entry restored):", *("  " + r for r in recovery_lines(report))]
    if report["fuzz"]:
        lines.append(f"fuzz: {len(report['fuzz'])} stage check(s) failed; smallest failing parameters found:")
        for f in report["fuzz"]:
            failed = "; ".join(
                f"{s} {v['metric']} = {v['value']:.3g} (threshold {v['threshold']:g})" for s, v in f["failed"].items()
            )
            lines.append(f"  {f['condition']}({_params(f['params'])}) on {f['task_id']}: {failed}")
    if report["directional"]:
        lines.append(f"directional: {len(report['directional'])} reversal(s), a more severe setting shifted less:")
        for d in report["directional"]:
            lines.append(
                f"  {d['condition']} task {d['task']}: D_repr {d['d_repr_milder']:.3g} at "
                f"{_params(d['milder'])} -> {d['d_repr_harsher']:.3g} at {_params(d['harsher'])}"
            )
    if report["frontier"]:
        lines.append("breaking points (mildest failing setting per stage; margin: beyond the paper's setting):")
        lines += text_table(FRONTIER_HEADER, frontier_rows(report), "  ", rule=False)
    return lines


def markdown(report: dict) -> str:
    lines = [
        f"# wmrobust report: {report['model']['spec']} on {report['env']}",
        "",
        f"Created {report['created']}; model digest `{report['model']['digest']}`; task set "
        f"`{(report['taskset']['version'] or '')[:16]}`; seed {report['seed']}; planner {report['planner']}; "
        f"thresholds from {report['thresholds']['source']}.",
        "",
    ]
    measures = report.get("measures") or {}
    if measures.get("distance"):
        lines += [
            f"Latent distance d: {measures['distance']}. d_step = {_fmt(report['d_step'])}: {measures['d_step']}. "
            f"{measures['residual']}.",
            "",
        ]
    if report.get("simulator_drift"):
        lines += [
            f"**Simulator drift (--wm-allow-drift):** {report['simulator_drift']['summary']}. Not comparable by "
            "the release gate.",
            "",
        ]
    if report.get("interrupted"):
        lines += ["**Interrupted run:** a partial report of the tests that finished.", ""]
    if report["conditions"]:
        lines += ["| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
        lines += ["| " + " | ".join(r) + " |" for r in rows(report)]
        degraded = report.get("degraded_runs") or {"computed": 0, "reused": 0}
        lines += [
            "",
            f"Clean runs computed {report['clean_runs']['computed']}, reused {report['clean_runs']['reused']}; "
            f"degraded runs computed {degraded['computed']}, reused {degraded['reused']}.",
            "",
        ]
    if report["conditions"] and wants_table2(report):
        lines += [
            "## By model",
            "",
            "Stage 1 normalised within each model; success: degraded successes / tasks (planner-exposed subset).",
            "",
            "| " + " | ".join(TABLE2_HEADER) + " |",
            "|" + "---|" * len(TABLE2_HEADER),
        ]
        lines += ["| " + " | ".join(r) + " |" for r in table2_rows(report)] + [""]
    if report["transitions"]:
        lines += ["## Outcome transitions", "", *(f"* {t}" for t in transition_lines(report)), ""]
    if report["recovery"]:
        lines += [
            "## Recovery counterfactual",
            "",
            "Plans at the same start state from the degraded window, the degraded "
            "window with only its latest entry restored, and the clean window (same seed).",
            "",
            *(f"* {r}" for r in recovery_lines(report)),
            "",
        ]
    if report["fuzz"] or report["directional"]:
        lines += [
            "## Fuzzing",
            "",
            "| test | condition | parameters | task | failed stage checks |",
            "|---|---|---|---|---|",
        ]
        lines += [
            f"| `{f['test'].split('::')[-1]}` | {f['condition']} | {_params(f['params'])} | {f['task_id']} | "
            + "; ".join(f"{s}: {v['metric']} = {v['value']:.3g} vs {v['threshold']:g}" for s, v in f["failed"].items())
            + " |"
            for f in report["fuzz"]
        ]
        lines += [
            f"| `{d['test'].split('::')[-1]}` | {d['condition']} | {_params(d['milder'])} -> {_params(d['harsher'])}"
            f" | {d['task']} | directional: D_repr {d['d_repr_milder']:.3g} -> {d['d_repr_harsher']:.3g} |"
            for d in report["directional"]
        ]
        lines.append("")
    if report["frontier"]:
        lines += [
            "## Breaking points",
            "",
            "| " + " | ".join(FRONTIER_HEADER) + " |",
            "|" + "---|" * len(FRONTIER_HEADER),
        ]
        lines += ["| " + " | ".join(r) + " |" for r in frontier_rows(report)]
        lines += ["", "Plots: `frontier-<condition>.png` beside this file.", ""]
    if report["checks"]:
        lines += ["## Checks", "", "| test | metric | value | threshold | result |", "|---|---|---|---|---|"]
        lines += [
            f"| `{c['test'].split('::')[-1]}` | {c['metric']} | {c['value']:.4g} | {c['threshold']:g} | "
            f"{MARKDOWN_OUTCOME[outcome_of(c)]} |"
            for c in report["checks"]
        ]
        lines += ["", check_counts(report) + "."]
    for name, entry in (report.get("extensions") or {}).items():  # what other plugins added (pytest_wmrobust_report)
        lines += ["", f"## {name}", "", "```json", json.dumps(entry, indent=1, default=str), "```"]
    return "\n".join(lines) + "\n"


MARKDOWN_OUTCOME = {"passed": "pass", "failed": "**FAIL**", "undecidable": "undecidable"}


def frontier_figures(report: dict) -> dict[str, bytes]:
    """One PNG per condition with breaking points: metric against severity per stage."""
    from dataclasses import fields

    from .frontier import Frontier, figure

    names = {f.name for f in fields(Frontier)}
    by_condition: dict[str, dict] = {}
    for f in report["frontier"]:
        by_condition.setdefault(f["condition"], {})[f["stage"]] = Frontier(**{k: v for k, v in f.items() if k in names})
    return {name: figure(found) for name, found in by_condition.items()}


FIGURE_CAPTION = (
    "One panel per stage, one bar per condition (blue: visual, orange: temporal); the black segment at "
    "each bar is that check's threshold. Stage 4 shows dSR (degraded minus clean success rate) with its "
    "Tango 95% interval, whose lower end is what the check tests, and, as a diamond, dSR on the "
    "planner-exposed subset of a temporal condition. Red outline: failed check; grey hatch: undecidable "
    "at this task count."
)
FIGURE_STAGES = (  # panel title, (section, key) of the value, threshold key, check name
    ("Stage 1: D_repr (lower is better)", ("internal", "d_repr"), "repr_max", "representation_shift"),
    ("Stage 2: D5 / Dcontext (lower is better)", ("internal", "residual"), "residual_max", "prediction_residual"),
    (
        "Stage 3: same-top fraction (higher is better)",
        ("internal", "same_top_fraction"),
        "same_top_min",
        "planner_preference",
    ),
    ("Stage 4: dSR, Tango 95% interval", ("outcome", "dsr"), "dsr_lower_min", "task_outcome"),
)


def figure_png(report: dict) -> bytes:
    """The stage-wise figure: one panel per stage, a bar per condition, each check's threshold drawn at its bar.

    Stage 4 shows dSR with its Tango 95% interval (the check is on the interval's lower end) and, for temporal
    conditions, dSR on the planner-exposed subset. Failed checks are outlined red, undecidable ones hatched grey.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = list(report["conditions"])
    res = [report["conditions"][k] for k in keys]
    names = [
        r["condition"]["name"] if isinstance(r.get("condition"), dict) else k for k, r in zip(keys, res, strict=True)
    ]
    labels = keys if len({r.get("model") for r in res}) > 1 else names
    limits = report.get("thresholds", {}).get("values", {})
    verdicts = {(c.get("key", c["condition"]), c["check"]): outcome_of(c) for c in report["checks"]}
    colours = ["#3b75af" if r["condition"]["family"] == "visual" else "#d1803a" for r in res]
    x = list(range(len(keys)))
    fig, axes = plt.subplots(1, 4, figsize=(18, 4.6), constrained_layout=True)
    for ax, (title, (section, key), limit_key, check) in zip(axes, FIGURE_STAGES, strict=True):
        values = [float("nan") if r["stages"][section].get(key) is None else r["stages"][section][key] for r in res]
        bars = ax.bar(x, values, color=colours, width=0.7)
        for i, (bar, k) in enumerate(zip(bars, keys, strict=True)):
            outcome = verdicts.get((k, check))
            if outcome == "failed":
                bar.set_edgecolor("red")
                bar.set_linewidth(2)
            elif outcome == "undecidable":
                bar.set_hatch("//")
                bar.set_edgecolor("grey")
            limit = limits.get(k, {}).get(limit_key)
            if limit is not None:
                ax.hlines(limit, i - 0.45, i + 0.45, color="k", lw=1.6, label="threshold" if i == 0 else None)
        if section == "outcome":
            low = [r["stages"]["outcome"]["ci_low"] for r in res]
            high = [r["stages"]["outcome"]["ci_high"] for r in res]
            ax.errorbar(
                x,
                values,
                yerr=[
                    [v - lo for v, lo in zip(values, low, strict=True)],
                    [hi - v for v, hi in zip(values, high, strict=True)],
                ],
                fmt="none",
                ecolor="k",
                capsize=3,
                lw=1,
                label="95% interval",
            )
            exposed = [_exposed_dsr(r.get("exposure") or {}) for r in res]
            if any(e is not None for e in exposed):
                ax.scatter(
                    [i for i, e in zip(x, exposed, strict=True) if e is not None],
                    [e for e in exposed if e is not None],
                    marker="D",
                    color="k",
                    s=18,
                    zorder=3,
                    label="dSR, planner-exposed subset",
                )
            ax.axhline(0, color="grey", lw=0.8)
        elif "same-top" in title:
            ax.set_ylim(0, 1.05)
        ax.set_title(title, fontsize=10)
        ax.set_xticks(x, labels, rotation=60, ha="right", fontsize=8)
        ax.legend(fontsize=7, loc="best")
    counts = check_counts(report) if report["checks"] else "no checks"
    fig.suptitle(
        f"{report['model']['spec']} on {report['env']}, {report.get('profile', '')} planner; blue: visual, "
        f"orange: temporal; red outline: failed check, grey hatch: undecidable; {counts}",
        fontsize=10,
    )
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def _exposed_dsr(exposure: dict) -> float | None:
    """dSR on a temporal condition's planner-exposed subset (degraded minus clean success rate), None if none."""
    sub = exposure.get("exposed_subset") if exposure.get("kind") else None
    if not sub or not sub.get("n"):
        return None
    return (sub["degraded_successes"] - sub["clean_successes"]) / sub["n"]


def html(report: dict, frontier_pngs: dict[str, bytes] | None = None, images: dict[str, bytes] | None = None) -> str:
    """A self-contained page: the stage-wise figure, the table, each condition's worst-task window, breaking points."""

    def img(png: bytes, alt: str) -> str:
        kind = "jpeg" if png[:2] == b"\xff\xd8" else "png"  # the frames are JPEG, the figures PNG
        return (
            f"<img alt='{alt}' src='data:image/{kind};base64,{base64.b64encode(png).decode()}' style='max-width:100%'>"
        )

    body = []
    if report["conditions"]:
        table = "".join("<tr>" + "".join(f"<td>{html_lib.escape(c)}</td>" for c in r) + "</tr>" for r in rows(report))
        head = "".join(f"<th>{html_lib.escape(h)}</th>" for h in HEADER)
        body += [
            img(figure_png(report), "stage-wise figure"),
            f"<p>{html_lib.escape(FIGURE_CAPTION)}</p>",
            f"<table><tr>{head}</tr>{table}</table>",
        ]
    if images:
        body.append(
            "<h2>What the model saw</h2><p>Per condition, its worst task's first planning window (the "
            "history the planner consumed at the start state): clean sensing above, degraded below; "
            "<code>t=</code> is the env step each entry shows, <code>*</code> marks a corrupted entry.</p>"
        )
        for key, png in images.items():
            meta = report.get("frames", {}).get(key, {})
            body.append(
                f"<h3>{html_lib.escape(key)}: {html_lib.escape(meta.get('task', ''))} "
                f"({html_lib.escape(meta.get('why', ''))})</h3>" + img(png, f"first window under {key}")
            )
    for name, png in (frontier_pngs if frontier_pngs is not None else frontier_figures(report)).items():
        body.append(f"<h2>Breaking points: {html_lib.escape(name)}</h2>" + img(png, f"breaking points of {name}"))
    return (
        f"<!doctype html><html><head><meta charset='utf-8'><title>wmrobust report</title><style>"
        f"body{{font-family:sans-serif;margin:2em}}td,th{{padding:3px 8px;border-bottom:1px solid #ddd;"
        f"text-align:left}}pre{{font-size:12px;overflow-x:auto;background:#f6f6f6;padding:1em}}</style></head><body>"
        f"<h1>wmrobust: {html_lib.escape(report['model']['spec'])} on "
        f"{html_lib.escape(report['env'])}</h1><p>{html_lib.escape(report['created'])}, seed {report['seed']}, "
        f"planner {html_lib.escape(str(report['planner']))}</p>{''.join(body)}"
        f"<pre>{html_lib.escape(markdown(report))}</pre></body></html>"
    )


def frames_file(key: str) -> str:
    """The PNG beside the report holding condition ``key``'s worst-task window (``dinowm/low_light`` -> a file name)."""
    return f"frames-{key.replace('/', '-')}.jpg"


def write_reports(report: dict, folder: Path, images: dict[str, bytes] | None = None) -> Path:
    """``report.json``, ``report.md``, ``report.html`` (and breaking-point plots) into ``folder``, as one set.

    The files are written to a fresh folder beside ``folder`` and swapped in by rename, so a reader never sees
    files of two runs mixed; files there that the report does not write are carried over (hard links). A run
    marked ``interrupted`` never replaces a complete report: it goes to ``<folder>.interrupted`` instead.
    Returns the folder written.
    """
    if report.get("interrupted") and _holds_complete_report(folder):
        folder = folder.with_name(folder.name + ".interrupted")
    pngs, images = frontier_figures(report), images or {}
    files = {f"frontier-{name}.png": png for name, png in pngs.items()}
    files |= {frames_file(key): png for key, png in images.items()}
    files |= {
        "report.json": json.dumps(report, indent=1, allow_nan=True).encode(),
        "report.md": markdown(report).encode(),
        "report.html": html(report, pngs, images).encode(),
    }
    write_folder_atomic(folder, files, keep=lambda name: not _is_report_file(name))
    return folder


def _is_report_file(name: str) -> bool:
    return name.startswith(("report.", "frontier-", "frames-")) and name.endswith(
        (".json", ".md", ".html", ".png", ".jpg")
    )


def _holds_complete_report(folder: Path) -> bool:
    try:
        old = json.loads((folder / "report.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(old, dict) and not old.get("interrupted")
