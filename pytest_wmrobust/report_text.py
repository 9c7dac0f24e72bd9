"""The report as text: the terminal table and the rows, lines and tables Markdown and HTML share."""

from __future__ import annotations

from . import stages
from .report import check_counts, failed_checks


def rows(report: dict) -> list[list[str]]:
    """Table rows: one per condition, headline numbers of each stage."""
    failed = failed_checks(report)
    out = []
    for name, res in report["conditions"].items():
        s, o = res["stages"]["internal"], res["stages"]["outcome"]
        stage4 = (
            ["not measured", "-", "-"]  # recorded episodes: no closed loop
            if o is None
            else [
                f"{o['sr_clean']:.0%}->{o['sr_degraded']:.0%}",
                f"{o['dsr']:+.2f} [{o['ci_low']:+.2f},{o['ci_high']:+.2f}]",
                f"{o['down_flips']}/{o['up_flips']}",
            ]
        )
        out.append(
            [
                name,
                f"{s['d_repr']:.3f}",
                f"{s['residual']:.3f}",
                f"{s['median_rank']:g}",
                f"{s['worst_rank']}",
                f"{s['same_top']}/{s['n']}",
                *stage4,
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


def precision_of(report: dict) -> str:
    """What the model's rollouts computed in (``--wm-precision`` resolved), as the report's numerics record it."""
    return str((report.get("numerics") or {}).get("precision", "fp32"))


def _exposure_cell(e: dict) -> str:
    """Temporal exposure: tasks exposed (latest entry stale) / tasks; exposed-subset success, clean -> degraded."""
    if not e or not e.get("kind"):
        return "-"
    if e.get("first_call_only"):  # recorded episodes: the first planning window of each start point
        return f"first window {e['tasks_first_call_exposed']} ({e['tasks_first_call_latest_exposed']})/{e['n']}"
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
        f"seed {report['seed']}, planner {report['planner']}, rollouts in {precision_of(report)}, "
        f"d_step {fmt(report['d_step'])} ({'every recorded episode' if report.get('recorded') else 'whole task set'}); "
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
    if rec := report.get("recorded"):
        lines.append(recorded_line(rec))
    if report.get("simulator_drift"):
        lines.append(
            f"SIMULATOR DRIFT (--wm-allow-drift): {report['simulator_drift']['summary']}; "
            "this report is not comparable by the release gate"
        )
    return "\n".join(lines)


def recorded_line(rec: dict) -> str:
    """Where a recorded run's start points came from (Stages 1-3 only)."""
    return (
        f"recorded episodes: {rec['folder']} ({len(rec['episodes'])} files, {rec['start_points']} start points, "
        f"every {rec['stride']} steps, goal {rec['goal_offset']} steps on unless recorded); Stages 1-3 of each "
        "start's first planning call; Stage 4 not measured (no closed loop)"
    )


def fmt(x: object) -> str:
    return "-" if x is None else f"{x:.3g}" if isinstance(x, float) else str(x)


def params_text(params: dict) -> str:
    return ", ".join(f"{k}={fmt(v)}" for k, v in params.items())


FRONTIER_HEADER = [
    "condition",
    "stage",
    "check",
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
        rule = f.get("rule") or f"{f['metric']} {'>=' if f['stage'] == 'planning' else '<'} {f['threshold']:g}"
        breaks = "never" if f["breaking_value"] is None else f"{f['param']}={fmt(f['breaking_value'])}"
        out.append(
            [
                f["condition"],
                f["stage"],
                rule,
                breaks,
                fmt(f["last_pass_value"]),
                fmt(f["precision"]),
                fmt(f["reference_value"]),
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


CALIBRATION_HEADER = ["stage", "threshold", "noise source", "median", "p95", "judged on noise", "verdict", "suggested"]


def calibration_rows(report: dict) -> list[list[str]]:
    """Per stage test of --suite=calibrate: the noise source nearest to failing the run's threshold, its per-task
    median and 95th percentile (Stage 4: the dSR and its interval's lower end), the verdict, the suggestion."""
    out = []
    for row in report.get("calibration", []):
        check, floor, suggested = row["check"], row["floor"][row["source"]], row.get("suggested")
        per_task = "p95" in floor
        out.append(
            [
                row["stage"],
                f"{row['threshold_key']} = {fmt(row['threshold'])}",
                row["source"],
                fmt(floor["median"]) if per_task else fmt(floor.get("dsr", floor.get("aggregate"))),
                fmt(floor["p95"]) if per_task else fmt(floor.get("ci_low", "-")),
                f"{check['metric']} = {check['value']:.3g}",
                check.get("outcome", "passed" if check["passed"] else "failed"),
                "-" if not suggested else f"{suggested['value']:g}",
            ]
        )
    return out


def calibration_notes(report: dict) -> list[str]:
    """What the table leaves out: how often re-rendering gave bit-identical windows (every stage 0 there)."""
    for row in report.get("calibration", []):
        f = row["floor"].get("rerendered")
        if f and "identical_windows" in f:
            return [
                f"rerendered: {f['identical_windows']}/{f['tasks']} first windows bit-identical to the run's "
                "own rendering (Stages 1-3 read 0 there by construction)"
            ]
    return []


def suggested_toml(report: dict) -> str:
    """The thresholds --suite=calibrate suggests, as a ``[tool.wmrobust.models.<model>]`` block ('' without)."""
    from .calibration import toml_block

    rows = report.get("calibration", [])
    suggested = {r["threshold_key"]: r["suggested"] for r in rows if r.get("suggested")}
    if not suggested:
        return ""
    margin = rows[0]["margin"]
    where = (
        f"{report['env']}, {report['taskset']['tasks'] or 'all'} tasks, seed {report['seed']}, "
        f"{report.get('profile', '')} planner, {precision_of(report)}, margin {margin:g}"
    )
    return toml_block(report["model"]["spec"], suggested, where)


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
        success = "not measured" if o is None else f"{round(o['sr_degraded'] * o['n'])}/{o['n']}"
        if o is not None and e.get("kind"):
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
    if report.get("calibration"):
        lines += ["noise floor (nothing degraded; --suite=calibrate):"]
        lines += text_table(CALIBRATION_HEADER, calibration_rows(report), "  ", rule=False)
        lines += ["  " + n for n in calibration_notes(report)]
        lines += ["suggested thresholds (also suggested-thresholds.toml beside the report):"]
        lines += ["  " + line for line in suggested_toml(report).splitlines()]
    if report["recovery"]:
        lines += ["recovery counterfactual (latest entry restored):", *("  " + r for r in recovery_lines(report))]
    if report["fuzz"]:
        lines.append(f"fuzz: {len(report['fuzz'])} stage check(s) failed; smallest failing parameters found:")
        for f in report["fuzz"]:
            failed = "; ".join(
                f"{s} {v['metric']} = {v['value']:.3g} (threshold {v['threshold']:g})" for s, v in f["failed"].items()
            )
            lines.append(f"  {f['condition']}({params_text(f['params'])}) on {f['task_id']}: {failed}")
    if report["directional"]:
        lines.append(f"directional: {len(report['directional'])} reversal(s), a more severe setting shifted less:")
        for d in report["directional"]:
            lines.append(
                f"  {d['condition']} task {d['task']}: D_repr {d['d_repr_milder']:.3g} at "
                f"{params_text(d['milder'])} -> {d['d_repr_harsher']:.3g} at {params_text(d['harsher'])}"
            )
    if report["frontier"]:
        lines.append("breaking points (mildest failing setting per stage; margin: beyond the paper's setting):")
        lines += text_table(FRONTIER_HEADER, frontier_rows(report), "  ", rule=False)
    return lines
