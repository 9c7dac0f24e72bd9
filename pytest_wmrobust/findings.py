"""Which of the paper's findings hold in a run: ``python -m pytest_wmrobust.findings report.json``.

Reads a ``--suite=sensing`` report (and optionally a cube and a recovery
report) and lists every quantitative finding of the paper's Section 4 and
Table 2 that a report can decide, each with the paper's numbers, this run's and
a verdict: holds, does not hold, or not measured. A finding that does not hold
is said as plainly as one that does: it is a finding about the model.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path

from scipy.stats import spearmanr

Decide = Callable[[], tuple[str, bool]]  # a claim's check: the report's numbers as text, and whether it holds

STAGES = {  # stage -> (label, how bad a condition is there: higher = worse)
    "Stage 1": ("D_repr", lambda r: r["stages"]["internal"]["d_repr"]),
    "Stage 2": ("D5/Dcontext", lambda r: r["stages"]["internal"]["residual"]),
    "Stage 3": (
        "median clean-winner rank, then fewer same-top",
        lambda r: r["stages"]["internal"]["median_rank"] - r["stages"]["internal"]["same_top_fraction"] / 2,
    ),
    "Stage 4": ("dSR (lower = worse)", lambda r: -r["stages"]["outcome"]["dsr"]),
}


@dataclass
class Claim:
    """One quantitative finding of the paper, its numbers, this run's numbers, and whether it holds here."""

    claim: str  # as the paper states it (with the criterion used here, where the paper gives none)
    paper: str
    here: str
    holds: bool | None  # None: this report cannot decide it (not measured)


def _internal(report: dict, name: str) -> dict:
    return report["conditions"][name]["stages"]["internal"]


def _outcome(report: dict, name: str) -> dict:
    return report["conditions"][name]["stages"]["outcome"]


def _missing(cond: dict, *names: str) -> str | None:
    gone = [n for n in names if n not in cond]
    return f"not in this report: {', '.join(gone)}" if gone else None


def _pct(x: float) -> str:
    return f"{100 * x:+.1f} pts"


def _family_rows(report: dict, family: str) -> list[dict]:
    return [
        row for res in report["conditions"].values() if res["condition"]["family"] == family for row in res["per_task"]
    ]


def claims(report: dict) -> list[Claim]:
    """Every quantitative finding of the paper's Section 4.1-4.2 that a sensing report can decide, in its order."""
    cond = report["conditions"]
    out: list[Claim] = []

    def add(names: tuple[str, ...], claim: str, paper: str, decide: Decide | None) -> None:
        gone = _missing(cond, *names) or (
            "" if decide is not None else "not in this report (an older report without the data this finding needs)"
        )
        if gone or decide is None:  # (no decide: gone says why)
            out.append(Claim(claim, paper, gone, None))
        else:
            here, holds = decide()
            out.append(Claim(claim, paper, here, bool(holds)))

    def attenuated(*names: str) -> Decide:
        """Stage 2 below 0.1 and median rank 1 for every one of ``names``."""

        def decide() -> tuple[str, bool]:
            rows = {n: _internal(report, n) for n in names}
            here = "; ".join(
                f"{n}: Stage 1 {s['d_repr']:.3g}, Stage 2 {s['residual']:.3g}, median rank {s['median_rank']:g}"
                for n, s in rows.items()
            )
            return here, all(s["residual"] < 0.1 and s["median_rank"] == 1 for s in rows.values())

        return decide

    add(
        ("low_light", "overexposure"),
        "Low-light and overexposure attenuate downstream: a Stage 1 shift, but Stage 2 falls below 0.1 and the "
        "median clean-winner rank stays 1.",
        "Stage 1 1.384 / 2.224; Stage 2 0.054 / 0.083; median rank 1 / 1",
        attenuated("low_light", "overexposure"),
    )

    def persistence() -> tuple[str, bool]:
        sc = _internal(report, "substitution_current")
        appearance = {n: _internal(report, n) for n in ("low_light", "overexposure")}
        here = (
            f"substitution_current Stage 1 {sc['d_repr']:.3g}, Stage 2 {sc['residual']:.3g}, median rank "
            f"{sc['median_rank']:g}; low_light / overexposure Stage 1 {appearance['low_light']['d_repr']:.3g} / "
            f"{appearance['overexposure']['d_repr']:.3g}, Stage 2 {appearance['low_light']['residual']:.3g} / "
            f"{appearance['overexposure']['residual']:.3g}"
        )
        return here, (
            sc["d_repr"] < min(v["d_repr"] for v in appearance.values())
            and sc["residual"] > max(v["residual"] for v in appearance.values())
            and sc["median_rank"] > 1
        )

    add(
        ("substitution_current", "low_light", "overexposure"),
        "Substitution-current has a smaller Stage 1 shift than low-light and overexposure but persists further: a "
        "larger Stage 2 and a median rank above 1.",
        "Stage 1 0.792; Stage 2 0.571; median rank 19",
        persistence,
    )

    def same_top_split() -> tuple[str, bool]:
        o, w = _internal(report, "overexposure"), _internal(report, "water_drop")
        here = (
            f"Stage 2 {o['residual']:.3g} vs {w['residual']:.3g}; median rank {o['median_rank']:g} vs "
            f"{w['median_rank']:g}; same-top {o['same_top']}/{o['n']} vs {w['same_top']}/{w['n']}; worst rank "
            f"{o['worst_rank']} vs {w['worst_rank']} (overexposure vs water_drop)"
        )
        return here, w["same_top"] < o["same_top"] and w["worst_rank"] > o["worst_rank"]

    add(
        ("overexposure", "water_drop"),
        "Overexposure and water drop, alike at Stage 2 and in median rank, differ in same-top reordering: water drop "
        "keeps the clean winner on top in fewer tasks and has a worse worst rank.",
        "Stage 2 0.083 / 0.097; median rank 1 / 2; same-top 34/50 vs 23/50; worst rank 8 vs 26",
        same_top_split,
    )

    def appearance_drop() -> tuple[str, bool]:
        rows = {n: _outcome(report, n) for n in ("low_light", "overexposure")}
        here = "; ".join(
            f"{n}: SR {o['sr_clean']:.0%} -> {o['sr_degraded']:.0%} (dSR {_pct(o['dsr'])})" for n, o in rows.items()
        )
        return here, all(o["dsr"] < 0 for o in rows.values())

    add(
        ("low_light", "overexposure"),
        "Despite attenuating internally, low-light and overexposure lower Stage 4 "
        "success (negative dSR point estimates).",
        "SR 60% -> 52% / 50% (dSR -8.0 / -10.0 pts)",
        appearance_drop,
    )

    def delays_up() -> tuple[str, bool]:
        rows = {n: (_internal(report, n), _outcome(report, n)) for n in ("delay_5", "delay_10")}
        here = "; ".join(
            f"{n}: Stage 2 {s['residual']:.3g}, median rank {s['median_rank']:g}, SR {o['sr_clean']:.0%} -> "
            f"{o['sr_degraded']:.0%} (dSR {_pct(o['dsr'])})"
            for n, (s, o) in rows.items()
        )
        return here, all(s["residual"] >= 0.3 and s["median_rank"] > 1 and o["dsr"] > 0 for s, o in rows.values())

    add(
        ("delay_5", "delay_10"),
        "Delay-5 and Delay-10 leave high Stage 2 residuals (>= 0.3) and shift the median "
        "rank, yet Stage 4 success increases (positive dSR point estimates).",
        "Stage 2 0.326 / 0.705; median rank 32 / 89.5; SR 60% -> 66% / 66%",
        delays_up,
    )

    def blur_largest() -> tuple[str, bool]:
        shifts = {n: _internal(report, n)["d_repr"] for n in cond}
        top = max(shifts, key=lambda n: shifts[n])
        return (
            f"largest Stage 1: {top} ({shifts[top]:.3g}); motion_blur {shifts['motion_blur']:.3g}, rank "
            f"{sorted(shifts.values(), reverse=True).index(shifts['motion_blur']) + 1} of {len(shifts)}",
            top == "motion_blur",
        )

    add(
        ("motion_blur",),
        "Motion blur produces the largest Stage 1 shift of all conditions.",
        "largest of the ten (Figure 3)",
        blur_largest,
    )

    def blur_smaller_drop() -> tuple[str, bool]:
        mb, oe = _outcome(report, "motion_blur"), _outcome(report, "overexposure")
        return (
            f"dSR motion_blur {_pct(mb['dsr'])}, overexposure {_pct(oe['dsr'])}",
            mb["dsr"] < 0 and mb["dsr"] > oe["dsr"],
        )

    add(
        ("motion_blur", "overexposure"),
        "Motion blur lowers success, but by fewer points than overexposure.",
        "dSR -8.0 vs -10.0 pts",
        blur_smaller_drop,
    )

    def ordering() -> tuple[str, bool]:
        names = list(cond)
        keys = list(STAGES)
        orders = {stage: sorted(names, key=lambda n: -fn(cond[n])) for stage, (_, fn) in STAGES.items()}
        values = {stage: [fn(cond[n]) for n in names] for stage, (_, fn) in STAGES.items()}
        rhos = [f"{a}->{b} Spearman {spearmanr(values[a], values[b]).statistic:+.2f}" for a, b in pairwise(keys)]
        tops = "; ".join(f"{s}: {', '.join(o[:3])}" for s, o in orders.items())
        return f"most disruptive three per stage: {tops}. {'; '.join(rhos)}", len(
            {tuple(o[:3]) for o in orders.values()}
        ) > 1

    add(
        (),
        "The ordering of conditions changes between stages: internal diagnostics do not match the Stage 4 "
        "point estimates.",
        "Figure 3: orderings differ across Stages 1-4",
        ordering if len(cond) >= 3 else None,
    )

    def intervals() -> tuple[str, bool]:
        rows = {n: _outcome(report, n) for n in cond}
        excl = [n for n, o in rows.items() if not o["ci_low"] <= 0 <= o["ci_high"]]
        return (
            f"{len(rows) - len(excl)} of {len(rows)} intervals include 0"
            + (f"; not: {', '.join(excl)}" if excl else ""),
            not excl,
        )

    add(
        (),
        "All paired 95% intervals of dSR include zero: no Stage 4 point estimate is evidence of a decrease, an "
        "increase, or of no effect.",
        "all ten intervals include 0",
        intervals if cond else None,
    )
    fams = {f: [n for n, r in cond.items() if r["condition"]["family"] == f] for f in ("visual", "temporal")}

    def opposite_means() -> tuple[str, bool]:
        mean = {f: sum(_outcome(report, n)["dsr"] for n in ns) / len(ns) for f, ns in fams.items()}
        return (
            f"mean dSR appearance {_pct(mean['visual'])}, temporal {_pct(mean['temporal'])}",
            mean["visual"] < 0 < mean["temporal"],
        )

    both = all(fams.values())
    add(
        (),
        "The two families have opposite mean dSR: appearance below zero, temporal above.",
        "appearance conditions mostly lower success, some temporal ones raise it",
        opposite_means if both else None,
    )
    trans: dict = next(iter(report.get("transitions", {}).values()), {})

    def flips() -> tuple[str, bool]:
        v, t = trans["visual"], trans["temporal"]
        down = {f: trans[f]["down_flips"] / max(trans[f]["clean_successes"], 1) for f in ("visual", "temporal")}
        up = {
            f: trans[f]["up_flips"] / max(trans[f]["pairs"] - trans[f]["clean_successes"], 1)
            for f in ("visual", "temporal")
        }
        here = (
            f"down-flips {v['down_flips']}/{v['clean_successes']} vs {t['down_flips']}/{t['clean_successes']}; "
            f"up-flips {v['up_flips']}/{v['pairs'] - v['clean_successes']} vs "
            f"{t['up_flips']}/{t['pairs'] - t['clean_successes']} (appearance vs temporal)"
        )
        return here, down["visual"] >= 2 * down["temporal"] and down["visual"] > 0 and abs(
            up["visual"] - up["temporal"]
        ) <= 0.1

    counted = {"visual", "temporal"} <= set(trans)
    add(
        (),
        "Down-flips (clean success -> failure) are markedly more frequent under appearance conditions (at "
        "least twice the temporal rate), while up-flips are similar (rates within 10 points).",
        "down 32/150 vs 4/150; up 15/100 vs 13/100",
        flips if counted else None,
    )

    def large_errors() -> tuple[str, bool]:
        v, t = trans["visual"], trans["temporal"]
        downs = v["down_flips"] + t["down_flips"]
        inside = v["down_flips_with_large_error"] + t["down_flips_with_large_error"]
        here = (
            f"+40 mm among clean successes {v['large_error_increases_among_clean_successes']}/{v['clean_successes']}"
            f" vs {t['large_error_increases_among_clean_successes']}/{t['clean_successes']}; {inside} of {downs} "
            "down-flips inside them"
        )
        return here, (
            v["large_error_increases_among_clean_successes"] > t["large_error_increases_among_clean_successes"]
            and downs > 0
            and inside >= 0.9 * downs
        )

    add(
        (),
        "Terminal-error increases of 40 mm or more among clean successes are more frequent under appearance "
        "conditions, and (nearly) every down-flip is one of them.",
        "32/150 vs 3/150; 35 of 36 down-flips",
        large_errors if counted else None,
    )

    def any_increase() -> tuple[str, bool]:
        rate = {}
        for f in ("visual", "temporal"):
            rows = [r for r in _family_rows(report, f) if r["clean"]["success"]]
            rate[f] = (
                sum(r["degraded"]["terminal_error_mm"] > r["clean"]["terminal_error_mm"] for r in rows),
                len(rows),
            )
        (a, na), (b, nb) = rate["visual"], rate["temporal"]
        return f"{a}/{na} vs {b}/{nb} (appearance vs temporal)", na > 0 and nb > 0 and abs(a / na - b / nb) <= 0.1

    add(
        (),
        "Any terminal-error increase among clean successes occurs at similar frequencies in both families "
        "(within 10 points).",
        "85/150 vs 79/150",
        any_increase if both else None,
    )

    def occlusion_split() -> tuple[str, bool]:
        rows = cond["transient_occlusion"]["per_task"]
        first_clean = [r for r in rows if r.get("first_window_clean")]
        large = [
            r
            for r in first_clean
            if r["clean"]["success"] and r["degraded"]["terminal_error_mm"] - r["clean"]["terminal_error_mm"] >= 40.0
        ]
        return (
            f"first plan clean in {len(first_clean)}/{len(rows)} tasks; +40 mm cases among them: {len(large)}",
            len(large) > 0,
        )

    add(
        ("transient_occlusion",),
        "Under transient occlusion some large-error cases occur in tasks whose first plan "
        "was clean, so initial-planning corruption is not necessary.",
        "first plan clean in 11/50 tasks; large-error cases in 2 of them",
        occlusion_split
        if all("first_window_clean" in r for r in cond.get("transient_occlusion", {}).get("per_task", []))
        else None,
    )

    add(
        ("frame_loss", "substitution_prior"),
        "Frame loss and substitution-prior leave small Stage 2 values (below 0.1) and median rank 1.",
        "Stage 1 0.463 / 0.790; Stage 2 0.045 / 0.037; median rank 1 / 1",
        attenuated("frame_loss", "substitution_prior"),
    )

    def prior_current() -> tuple[str, bool]:
        p, c = _internal(report, "substitution_prior"), _internal(report, "substitution_current")
        here = (
            f"Stage 1 {p['d_repr']:.3g} vs {c['d_repr']:.3g}; Stage 2 {p['residual']:.3g} vs {c['residual']:.3g}; "
            f"median rank {p['median_rank']:g} vs {c['median_rank']:g}; same-top {p['same_top']}/{p['n']} vs "
            f"{c['same_top']}/{c['n']} (prior vs current)"
        )
        return here, c["residual"] > p["residual"] and c["median_rank"] > p["median_rank"] and c["same_top"] < p[
            "same_top"
        ]

    add(
        ("substitution_prior", "substitution_current"),
        "A stale latest entry matters more than a stale older one: "
        "substitution-current exceeds substitution-prior at Stages 2 and 3.",
        "Stage 1 0.790 vs 0.792; Stage 2 0.037 vs 0.571; median rank 1 vs 19",
        prior_current,
    )

    def prior_displaces() -> tuple[str, bool]:
        p = _internal(report, "substitution_prior")
        moved = p["n"] - p["same_top"]
        return f"clean winner displaced from rank 1 in {moved}/{p['n']} tasks", moved >= 0.1 * p["n"]

    add(
        ("substitution_prior",),
        "Substitution-prior still displaces the clean winner from rank 1 in a good share "
        "of tasks (here: at least 10%), so the latest entry is not the only one that matters.",
        "22/50 tasks",
        prior_displaces,
    )

    def frame_loss_exposure() -> tuple[str, bool]:
        e = cond["frame_loss"]["exposure"]
        return (
            f"dropped frames in the planner's windows in {e['tasks_exposed']}/{e['n']} tasks, the latest entry in "
            f"{e['tasks_latest_exposed']}/{e['n']}",
            e["tasks_latest_exposed"] < e["tasks_exposed"] >= 0.5 * e["n"],
        )

    add(
        ("frame_loss",),
        "Under frame loss, dropped frames enter the consumed history in most tasks, the latest entry itself in fewer.",
        "46/50 and 21/50 tasks",
        frame_loss_exposure,
    )

    def delay_order() -> tuple[str, bool]:
        a, b = _internal(report, "delay_5"), _internal(report, "delay_10")
        pairs = {
            "D_repr": (a["d_repr"], b["d_repr"]),
            "D5/Dcontext": (a["residual"], b["residual"]),
            "median rank": (a["median_rank"], b["median_rank"]),
        }
        return (
            "; ".join(f"{k} {x:.3g} -> {y:.3g}" for k, (x, y) in pairs.items())
            + f"; same-top {a['same_top']}/{a['n']} -> {b['same_top']}/{b['n']}",
            all(y > x for x, y in pairs.values()) and b["same_top"] <= a["same_top"],
        )

    add(
        ("delay_5", "delay_10"),
        "Delay-10 exceeds Delay-5 at every internal stage.",
        "Stage 2 0.326 -> 0.705; median rank 32 -> 89.5",
        delay_order,
    )
    out.append(
        Claim(
            "Restoring only the latest observation moves the plan toward the clean one in most pairs "
            "(recovery counterfactual).",
            "7 of 10 pairs; median distance -16.63% (first action), -22.86% (sequence)",
            "not measured here: run `pytest --wm=dinowm --suite=recovery` and pass its report with --recovery",
            None,
        )
    )
    return out


def recovery_claim(report: dict) -> Claim:
    """The recovery finding from a ``--suite=recovery`` report."""
    rows = report.get("recovery") or []
    if not rows:
        return Claim(
            "Restoring only the latest observation moves the plan toward the clean one in most pairs "
            "(recovery counterfactual).",
            "7 of 10 pairs",
            "the recovery report holds no condition",
            None,
        )
    s = {"pairs": 0, "toward_clean": 0}
    for r in rows:
        s["pairs"] += r["summary"]["pairs"]
        s["toward_clean"] += r["summary"]["toward_clean"]
    here = "; ".join(
        f"{r['condition']}: {r['summary']['toward_clean']}/{r['summary']['pairs']} pairs, median distance "  # the
        f"{-r['summary']['median_decrease_first_action']:+.2%} (first action), "  # paper's sign: a change, < 0 nearer
        f"{-r['summary']['median_decrease_sequence']:+.2%} (sequence)"
        for r in rows
    )
    return Claim(
        "Restoring only the latest observation moves the plan toward the clean one in most pairs "
        "(recovery counterfactual).",
        "7 of 10 pairs; median distance -16.63% (first action), -22.86% (sequence)",
        here,
        s["pairs"] > 0 and s["toward_clean"] > s["pairs"] / 2,
    )


def _by_model(report: dict) -> dict[str, dict[str, dict]]:
    out: dict[str, dict[str, dict]] = {}
    for res in report["conditions"].values():
        out.setdefault(res["model"], {})[res["condition"]["name"]] = res
    return out


# the paper's Table 2: model -> condition -> (Stage 1, Stage 2, median rank, same-top, success)
TABLE2: dict[str, dict[str, tuple[float, float, float, str, str]]] = {
    "dinowm": {
        "low_light": (2.46, 0.228, 2, "6/17", "8/17"),
        "motion_blur": (4.69, 0.104, 3, "7/17", "14/17"),
        "delay_10": (1.88, 0.947, 93.5, "0/12", "14/17 (9/12)"),
    },
    "lewm": {
        "low_light": (7.13, 0.846, 93, "2/15", "2/15"),
        "motion_blur": (0.142, 0.954, 2, "7/15", "11/15"),
        "delay_10": (3.95, 0.990, 157, "0/5", "12/15 (2/5)"),
    },
}


def cube_claims(report: dict) -> list[Claim]:
    """The paper's claims about its Table 2 (two models on cube), from a ``--suite=cube`` report."""
    models = _by_model(report)
    if not {"dinowm", "lewm"} <= set(models):
        return []
    d, le = models["dinowm"], models["lewm"]
    out = []

    def order_changes(res: dict) -> tuple[str, bool]:
        orders = {stage: tuple(sorted(res, key=lambda c: -fn(res[c]))) for stage, (_, fn) in list(STAGES.items())[:3]}
        return "; ".join(f"{st}: {' > '.join(o)}" for st, o in orders.items()), len(set(orders.values())) > 1

    if len(d) >= 3:
        here, holds = order_changes(d)
        out.append(Claim("DINO-WM again shows different stage-wise orderings on cube.", "Table 2", here, holds))
    if {"low_light", "motion_blur"} <= set(d) & set(le):
        worst = {
            m: max(("low_light", "motion_blur"), key=lambda c: r[c]["stages"]["internal"]["d_repr"])
            for m, r in (("dinowm", d), ("lewm", le))
        }

        def s1(res: dict, c: str) -> float:
            return res[c]["stages"]["internal"]["d_repr"]

        out.append(
            Claim(
                "The most disruptive appearance degradation at Stage 1 depends on the model.",
                "DINO-WM low_light 2.46 / motion_blur 4.69; LeWM 7.13 / 0.142",
                f"DINO-WM low_light {s1(d, 'low_light'):.3g} / motion_blur {s1(d, 'motion_blur'):.3g}; LeWM "
                f"{s1(le, 'low_light'):.3g} / {s1(le, 'motion_blur'):.3g} (each in its own d_step)",
                worst["dinowm"] != worst["lewm"],
            )
        )
    if len(le) >= 3:
        here, holds = order_changes(le)
        out.append(
            Claim(
                "Stage-wise heterogeneity reappears in LeWM: the conditions' order changes between stages.",
                "Table 2",
                here,
                holds,
            )
        )
    if "delay_10" in d and "delay_10" in le:
        s = {m: r["delay_10"]["stages"]["internal"] for m, r in (("dinowm", d), ("lewm", le))}
        out.append(
            Claim(
                "Delay-10 persists into prediction (D5/Dcontext >= 0.5) and planner preference (median "
                "rank > 1) in both models.",
                "0.947 / 93.5 (DINO-WM), 0.990 / 157 (LeWM)",
                "; ".join(
                    f"{m}: D5/Dcontext {v['residual']:.3g}, median rank {v['median_rank']:g}, same-top "
                    f"{v['same_top']}/{v['n']}"
                    for m, v in s.items()
                ),
                all(v["residual"] >= 0.5 and v["median_rank"] > 1 for v in s.values()),
            )
        )
    return out


def table2_lines(report: dict) -> list[str]:
    """The paper's Table 2 beside this run's numbers, cell by cell."""
    models = _by_model(report)
    lines = [
        "| model | condition | Stage 1 paper / here | Stage 2 paper / here | median rank paper / here | "
        "same-top paper / here | success paper / here |",
        "|---|---|---|---|---|---|---|",
    ]
    for model, rows in TABLE2.items():
        for name, (s1, s2, rank, top, success) in rows.items():
            res = models.get(model, {}).get(name)
            if res is None:
                lines.append(f"| {model} | {name} | {s1} / - | {s2} / - | {rank} / - | {top} / - | {success} / - |")
                continue
            i, o = res["stages"]["internal"], res["stages"]["outcome"]
            sub = res.get("exposure", {}).get("exposed_subset", {})
            ours = f"{round(o['sr_degraded'] * o['n'])}/{o['n']}"
            if name.startswith("delay") and sub.get("n"):
                ours += f" ({sub['degraded_successes']}/{sub['n']})"
            lines.append(
                f"| {model} | {name} | {s1} / {i['d_repr']:.3g} | {s2} / {i['residual']:.3g} | {rank} / "
                f"{i['median_rank']:g} | {top} / {i['same_top']}/{i['n']} | {success} / {ours} |"
            )
    return lines


def _header(found: list[Claim]) -> str:
    held = sum(c.holds is True for c in found)
    decided = sum(c.holds is not None for c in found)
    return (
        f"**{held} of {len(found)} paper findings hold** ({decided - held} do not hold, "
        f"{len(found) - decided} not measured)."
    )


def _rows(found: list[Claim]) -> list[str]:
    verdicts = {True: "holds", False: "**does not hold**", None: "not measured"}
    return [
        "| finding | paper | this run | verdict |",
        "|---|---|---|---|",
        *(f"| {c.claim} | {c.paper} | {c.here} | {verdicts[c.holds]} |" for c in found),
    ]


def markdown(report: dict, source: str, recovery: dict | None = None) -> str:
    """The findings page: the primary scene-drawer findings (Section 4.1-4.2)."""
    found = claims(report)
    if recovery is not None:
        found[-1] = recovery_claim(recovery)
    n = len(next(iter(report["conditions"].values()))["per_task"]) if report["conditions"] else 0
    lines = [
        "# Findings: the paper's quantitative findings on the shipped model",
        "",
        f"Generated by `python -m pytest_wmrobust.findings {source}` from a real run (report created "
        f"{report.get('created', '?')}): model "
        f"`{report['model']['spec']}` (digest `{(report['model']['digest'] or '')[:12]}`), env {report['env']}, "
        f"{n} tasks, seed {report['seed']}, planner {report['planner']} (profile {report.get('profile')}). Where the "
        "paper names no criterion, the one used is stated in the finding.",
        "",
        _header(found),
        "",
    ]
    return "\n".join(lines + _rows(found)) + "\n"


def cube_markdown(report: dict, source: str) -> str:
    """The Table 2 section of the findings page."""
    found = cube_claims(report)
    n = {m: next(iter(r.values()))["tasks"] for m, r in _by_model(report).items()}
    return "\n".join(
        [
            "",
            "## Cube: DINO-WM and LeWM (the paper's Table 2)",
            "",
            f"From `{source}`: `pytest --wm=dinowm,lewm --suite=cube --wm-tasks="
            f"{','.join(map(str, report['taskset']['tasks'] or []))}`, the union of the two models' clean-solved cube "
            "tasks in their 50-task evaluations (`models/*/evaluations/`). Each task's clean run is independent, "
            "so the clean-solved subsets and every number are those of a 50-task run. "
            f"Planner {report['planner']}. Each model is evaluated on the tasks it solves clean: "
            f"DINO-WM {n.get('dinowm', 0)}, LeWM {n.get('lewm', 0)} of 50 (the "
            "paper: 17 and 15); with a handful of tasks a model's numbers are anecdotes, not estimates.",
            "",
            _header(found),
            "",
            *_rows(found),
            "",
            *table2_lines(report),
            "",
        ]
    )


def _read(path: Path) -> dict:
    try:
        report = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise SystemExit(f"{path}: not a readable report.json ({err})") from None
    if report.get("schema") != "pytest-wmrobust/report":
        raise SystemExit(f"{path}: not a pytest-wmrobust report (schema {report.get('schema')!r})")
    return report


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m pytest_wmrobust.findings", description=__doc__.splitlines()[0])
    parser.add_argument("report", type=Path, help="a --suite=sensing report.json")
    parser.add_argument("--cube", type=Path, default=None, help="a --suite=cube report.json of both models")
    parser.add_argument("--recovery", type=Path, default=None, help="a --suite=recovery report.json")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    text = markdown(_read(args.report), str(args.report), None if args.recovery is None else _read(args.recovery))
    if args.cube is not None:
        text += cube_markdown(_read(args.cube), str(args.cube))
    if args.out is None:
        print(text)
    else:
        from .atomic import write_text_atomic

        write_text_atomic(args.out, text)


if __name__ == "__main__":
    main()
