"""The report's figures (matplotlib, Agg): the stage-wise figure and one breaking-point plot per condition."""

from __future__ import annotations

import io

from .report import check_counts, outcome_of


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
        values = [
            float("nan") if (r["stages"][section] or {}).get(key) is None else r["stages"][section][key] for r in res
        ]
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
        if section == "outcome" and all(r["stages"]["outcome"] is None for r in res):
            ax.text(
                0.5,
                0.5,
                "not measured\n(recorded episodes:\nno closed loop)",
                ha="center",
                va="center",
                transform=ax.transAxes,
                fontsize=10,
                color="grey",
            )
        elif section == "outcome":
            nan = {"ci_low": float("nan"), "ci_high": float("nan")}
            low = [(r["stages"]["outcome"] or nan)["ci_low"] for r in res]
            high = [(r["stages"]["outcome"] or nan)["ci_high"] for r in res]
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
