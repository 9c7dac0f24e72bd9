"""The report as Markdown (``report.md``)."""

from __future__ import annotations

import json

from .report import check_counts, outcome_of
from .report_text import (
    CALIBRATION_HEADER,
    FRONTIER_HEADER,
    HEADER,
    TABLE2_HEADER,
    calibration_notes,
    calibration_rows,
    fmt,
    frontier_rows,
    params_text,
    precision_of,
    recorded_line,
    recovery_lines,
    rows,
    suggested_toml,
    table2_rows,
    transition_lines,
    wants_table2,
)


def markdown(report: dict) -> str:
    lines = [
        f"# wmrobust report: {report['model']['spec']} on {report['env']}",
        "",
        f"Created {report['created']}; model digest `{report['model']['digest']}`; task set "
        f"`{(report['taskset']['version'] or '')[:16]}`; seed {report['seed']}; planner {report['planner']}; "
        f"rollouts in {precision_of(report)}; "
        f"thresholds from {report['thresholds']['source']}.",
        "",
    ]
    measures = report.get("measures") or {}
    if measures.get("distance"):
        lines += [
            f"Latent distance d: {measures['distance']}. d_step = {fmt(report['d_step'])}: {measures['d_step']}. "
            f"{measures['residual']}.",
            "",
        ]
    if report.get("recorded"):
        lines += [f"**Recorded episodes:** {recorded_line(report['recorded'])}.", ""]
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
    if report.get("calibration"):
        lines += [
            "## Noise floor",
            "",
            "Each stage where nothing is degraded and only what a run cannot control varies (one_step_older: the "
            "window one env step older; rerendered: the pre-roll rendered again; planner_seed: the clean loop "
            "under another planner seed). Per stage: the source nearest to failing the run's threshold, its "
            "per-task median and 95th percentile (Stage 4: dSR and its interval's lower end), and the threshold "
            "suggested from it.",
            "",
            "| " + " | ".join(CALIBRATION_HEADER) + " |",
            "|" + "---|" * len(CALIBRATION_HEADER),
        ]
        lines += ["| " + " | ".join(r) + " |" for r in calibration_rows(report)]
        lines += ["", *calibration_notes(report)]
        lines += ["", "Suggested thresholds (`suggested-thresholds.toml` beside this file):", "", "```toml"]
        lines += [suggested_toml(report).rstrip(), "```", ""]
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
            f"| `{f['test'].split('::')[-1]}` | {f['condition']} | {params_text(f['params'])} | {f['task_id']} | "
            + "; ".join(f"{s}: {v['metric']} = {v['value']:.3g} vs {v['threshold']:g}" for s, v in f["failed"].items())
            + " |"
            for f in report["fuzz"]
        ]
        lines += [
            f"| `{d['test'].split('::')[-1]}` | {d['condition']} | {params_text(d['milder'])} -> "
            f"{params_text(d['harsher'])} | {d['task']} | directional: D_repr {d['d_repr_milder']:.3g} -> "
            f"{d['d_repr_harsher']:.3g} |"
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
