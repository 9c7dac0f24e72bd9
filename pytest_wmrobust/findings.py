"""Which of the paper's qualitative findings hold in a run: ``python -m pytest_wmrobust.findings report.json``.

Reads a ``--suite=sensing`` report and checks, with the numbers, the paper's
claims that can be decided from it; prints Markdown (``--out`` writes it).
A claim that does not hold is said plainly: it is a finding about the model.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path

from scipy.stats import spearmanr

STAGES = {  # stage -> (label, how bad a condition is there: higher = worse)
    "Stage 1": ("D_repr", lambda r: r["stages"]["internal"]["d_repr"]),
    "Stage 2": ("D5/Dcontext", lambda r: r["stages"]["internal"]["residual"]),
    "Stage 3": ("median clean-winner rank, then fewer same-top",
                lambda r: r["stages"]["internal"]["median_rank"] - r["stages"]["internal"]["same_top_fraction"] / 2),
    "Stage 4": ("dSR (lower = worse)", lambda r: -r["stages"]["outcome"]["dsr"]),
}


@dataclass
class Claim:
    """One of the paper's findings, whether it holds here, and the numbers that decide it."""

    claim: str
    holds: bool | None  # None: the run cannot decide it
    evidence: str


def _internal(report: dict, name: str) -> dict:
    return report["conditions"][name]["stages"]["internal"]


def claims(report: dict) -> list[Claim]:
    """Every decidable claim, in the paper's order."""
    cond = report["conditions"]
    out: list[Claim] = []
    names = list(cond)
    if len(names) >= 3:
        orders = {stage: sorted(names, key=lambda n: -fn(cond[n])) for stage, (_, fn) in STAGES.items()}
        rhos = []
        keys = list(STAGES)
        for a, b in zip(keys, keys[1:]):
            rho = spearmanr([STAGES[a][1](cond[n]) for n in names], [STAGES[b][1](cond[n]) for n in names]).statistic
            rhos.append(f"{a}->{b} Spearman {rho:+.2f}")
        tops = "; ".join(f"{s}: {', '.join(o[:3])}" for s, o in orders.items())
        changed = len({tuple(o[:3]) for o in orders.values()}) > 1
        out.append(Claim("The ordering of conditions changes between stages (no single stage predicts the others).",
                         changed, f"most disruptive three per stage: {tops}. {'; '.join(rhos)}."))
    if {"substitution_prior", "substitution_current"} <= set(cond):
        p, c = _internal(report, "substitution_prior"), _internal(report, "substitution_current")
        persists = c["residual"] > p["residual"] and c["median_rank"] >= p["median_rank"] and c["same_top"] < p["same_top"]
        out.append(Claim(
            "substitution_current persists further than substitution_prior at similar Stage 1 "
            "(a stale latest entry matters more than a stale older one).", persists,
            f"Stage 1 {p['d_repr']:.3f} vs {c['d_repr']:.3f}; Stage 2 {p['residual']:.3f} vs {c['residual']:.3f}; "
            f"median rank {p['median_rank']:g} vs {c['median_rank']:g}; same-top {p['same_top']}/{p['n']} vs "
            f"{c['same_top']}/{c['n']} (prior vs current). The paper: 0.790 vs 0.792, 0.037 vs 0.571, rank 1 vs 19; "
            f"prior still displaced the clean winner in 22/50 tasks, here in {p['n'] - p['same_top']}/{p['n']}."))
    if {"delay_5", "delay_10"} <= set(cond):
        a, b = _internal(report, "delay_5"), _internal(report, "delay_10")
        pairs = {"D_repr": (a["d_repr"], b["d_repr"]), "D5/Dcontext": (a["residual"], b["residual"]),
                 "median rank": (a["median_rank"], b["median_rank"])}
        every = all(y > x for x, y in pairs.values()) and b["same_top"] <= a["same_top"]
        out.append(Claim("delay_10 exceeds delay_5 at every internal stage.", every,
                         "; ".join(f"{k} {x:.3g} -> {y:.3g}" for k, (x, y) in pairs.items())
                         + f"; same-top {a['same_top']}/{a['n']} -> {b['same_top']}/{b['n']}."))
    if "frame_loss" in cond and cond["frame_loss"].get("exposure", {}).get("n"):
        e, s = cond["frame_loss"]["exposure"], _internal(report, "frame_loss")
        out.append(Claim(
            "Under frame loss, dropped frames enter most consumed windows but the latest entry less often, and "
            "Stages 1-3 change little (median rank 1).",
            e["tasks_latest_exposed"] < e["tasks_exposed"] and s["median_rank"] == 1,
            f"dropped frames in the planner's windows in {e['tasks_exposed']}/{e['n']} tasks, the latest entry in "
            f"{e['tasks_latest_exposed']}/{e['n']} (paper: 46/50 and 21/50); D_repr {s['d_repr']:.3f}, "
            f"D5/Dcontext {s['residual']:.3f}, median rank {s['median_rank']:g}."))
    if names:
        big = max(names, key=lambda n: STAGES["Stage 3"][1](cond[n]))
        o = cond[big]["stages"]["outcome"]
        unchanged = o["ci_low"] <= 0 <= o["ci_high"]
        out.append(Claim(
            "A condition can shift planner preference strongly while task success stays unchanged "
            "(final success alone hides internal propagation).", unchanged,
            f"largest Stage 3 shift: {big} (median rank {_internal(report, big)['median_rank']:g}, same-top "
            f"{_internal(report, big)['same_top']}/{_internal(report, big)['n']}), dSR {o['dsr']:+.2f} "
            f"[{o['ci_low']:+.2f}, {o['ci_high']:+.2f}]."))
    return out


def _by_model(report: dict) -> dict[str, dict[str, dict]]:
    out: dict[str, dict[str, dict]] = {}
    for res in report["conditions"].values():
        out.setdefault(res["model"], {})[res["condition"]["name"]] = res
    return out


def cube_claims(report: dict) -> list[Claim]:
    """The paper's claims about its Table 2 (two models on cube), from a ``--suite=cube`` report."""
    models = _by_model(report)
    if not {"dinowm", "lewm"} <= set(models):
        return []
    d, le = models["dinowm"], models["lewm"]
    n = {m: next(iter(r.values()))["tasks"] for m, r in models.items()}
    out = []
    if {"low_light", "motion_blur"} <= set(d) & set(le):
        worst = {m: max(("low_light", "motion_blur"), key=lambda c: r[c]["stages"]["internal"]["d_repr"])
                 for m, r in (("dinowm", d), ("lewm", le))}
        s1 = lambda r, c: r[c]["stages"]["internal"]["d_repr"]  # noqa: E731
        out.append(Claim("The most disruptive appearance degradation at Stage 1 depends on the model.",
                         worst["dinowm"] != worst["lewm"],
                         f"DINO-WM: low_light {s1(d, 'low_light'):.3g}, motion_blur {s1(d, 'motion_blur'):.3g}; LeWM: "
                         f"low_light {s1(le, 'low_light'):.3g}, motion_blur {s1(le, 'motion_blur'):.3g} (each normalised by "
                         "its own d_step). The paper: DINO-WM 2.46 / 4.69, LeWM 7.13 / 0.142."))
    if "delay_10" in d and "delay_10" in le:
        s = {m: r["delay_10"]["stages"]["internal"] for m, r in (("dinowm", d), ("lewm", le))}
        persists = {m: v["residual"] >= 0.5 and v["median_rank"] > 1 for m, v in s.items()}
        out.append(Claim("delay_10 persists into prediction (D5/Dcontext >= 0.5) and planner preference (median rank > 1) "
                         "in both models.", all(persists.values()),
                         "; ".join(f"{m}: D5/Dcontext {v['residual']:.3g}, median rank {v['median_rank']:g}, same-top "
                                   f"{v['same_top']}/{v['n']}" for m, v in s.items())
                         + ". The paper: 0.947 / 93.5 (DINO-WM), 0.990 / 157 (LeWM)."))
    if len(le) >= 3:
        orders = {stage: tuple(sorted(le, key=lambda c: -fn(le[c]))) for stage, (_, fn) in list(STAGES.items())[:3]}
        out.append(Claim("Stage-wise heterogeneity reappears in LeWM: the conditions' order changes between stages.",
                         len(set(orders.values())) > 1,
                         "; ".join(f"{st}: {' > '.join(o)}" for st, o in orders.items()) + "."))
    out.append(Claim("Each model is evaluated on the cube tasks it solves clean (the denominators differ).", None,
                     f"clean-solved tasks: DINO-WM {n['dinowm']}, LeWM {n['lewm']} of 50 (the paper: 17 and 15). With "
                     f"{min(n.values())} task(s) a model's numbers are anecdotes, not estimates."))
    return out


def markdown(report: dict, source: str) -> str:
    """The findings page."""
    found = claims(report)
    held = sum(c.holds is True for c in found)
    lines = ["# Findings: the paper's qualitative claims on the shipped model", "",
             f"Generated by `python -m pytest_wmrobust.findings {source}` from a real run: model "
             f"`{report['model']['spec']}` (digest `{(report['model']['digest'] or '')[:12]}`), env {report['env']}, "
             f"{len(next(iter(report['conditions'].values()))['per_task']) if report['conditions'] else 0} tasks, "
             f"seed {report['seed']}, planner {report['planner']}.", "",
             f"{held} of {len(found)} claims hold here.", "", "| claim | holds here | numbers |", "|---|---|---|"]
    lines += _rows(found)
    return "\n".join(lines) + "\n"


def _rows(found: list[Claim]) -> list[str]:
    verdicts = {True: "yes", False: "**no**", None: "(context)"}
    return [f"| {c.claim} | {verdicts[c.holds]} | {c.evidence} |" for c in found]


def cube_markdown(report: dict, source: str) -> str:
    """The Table 2 section of the findings page."""
    found = cube_claims(report)
    decided = [c for c in found if c.holds is not None]
    return "\n".join([
        "", "## Cube: DINO-WM and LeWM (the paper's Table 2)", "",
        f"From `{source}`: `pytest --wm=dinowm,lewm --suite=cube --wm-tasks="
        f"{','.join(map(str, report['taskset']['tasks'] or []))}`, the union of the two models' clean-solved cube "
        "tasks in their 50-task evaluations (`models/*/evaluations/`). Each task's clean run is independent, so the "
        f"clean-solved subsets and every number are those of a 50-task run. Planner {report['planner']}.", "",
        f"{sum(c.holds is True for c in decided)} of {len(decided)} claims hold here.", "",
        "| claim | holds here | numbers |", "|---|---|---|", *_rows(found), ""])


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
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    text = markdown(_read(args.report), str(args.report))
    if args.cube is not None:
        text += cube_markdown(_read(args.cube), str(args.cube))
    if args.out is None:
        print(text)
    else:
        from .atomic import write_text_atomic

        write_text_atomic(args.out, text)


if __name__ == "__main__":
    main()
