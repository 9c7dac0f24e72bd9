"""Breaking points: the mildest severity at which each internal stage check fails, found by bisection.

For a condition with a scalar severity (:mod:`.severity`), each stage check is
evaluated on the run's fixed tasks at severity 0 (identity) and 1 (most
severe), then bisected ``steps`` times between the last passing and the first
failing severity: the breaking point is known to within ``2**-steps`` of the
searched range (or to the parameter's integer grid), for at most ``steps + 3``
evaluations per stage, shared between stages. Bisection assumes one crossing;
``sweep`` evaluates a dense grid to check that assumption.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field

from .checks import StageCheck
from .severity import Severity

Checks = dict[str, StageCheck]  # internal stage -> its check


@dataclass
class Frontier:
    """One stage's breaking point under one condition."""

    condition: str
    stage: str
    metric: str
    threshold: float
    param: str
    breaking_value: float | int | None  # mildest failing parameter value found; None: holds over the whole range
    breaking_severity: float | None
    last_pass_value: float | int | None  # the most severe passing value found; None: fails at the identity
    precision: float  # half-width of the final bracket, in parameter units
    reference_value: float | int  # the condition's default (the paper's setting)
    reference_severity: float
    evaluations: int
    points: list[dict] = field(default_factory=list)  # every evaluated severity: value, metric, passed
    rule: str = ""  # how the check reads (``D5/Dcontext < 0.5``); empty in reports written before it was kept

    @property
    def beyond_reference(self) -> bool:
        """True when the check still holds at the paper's severity (the breaking point is more severe)."""
        return self.breaking_severity is None or self.breaking_severity > self.reference_severity

    def describe(self) -> str:
        if self.breaking_value is None:
            return f"holds over the whole range ({self.param} up to its most severe searched value)"
        if self.last_pass_value is None:
            return f"fails already at the identity ({self.param}={self.breaking_value})"
        return (
            f"breaks at {self.param}={_fmt(self.breaking_value)} (last pass {_fmt(self.last_pass_value)}, "
            f"+/-{_fmt(self.precision)}); paper setting {_fmt(self.reference_value)}"
        )

    def to_dict(self) -> dict:
        return asdict(self) | {"beyond_reference": self.beyond_reference}


def _fmt(x: float | int) -> str:
    return f"{x:.3g}" if isinstance(x, float) else str(x)


def search(severity: Severity, evaluate: Callable[[dict], Checks], steps: int = 5) -> dict[str, Frontier]:
    """Bisect every stage check of ``evaluate(params)`` over ``severity``; one :class:`Frontier` per stage."""
    if steps < 1:
        raise ValueError(f"bisection steps must be a positive integer, got {steps!r}")
    seen: dict[float | int, Checks] = {}

    def at(s: float) -> Checks:
        value = severity.value(s)
        if value not in seen:
            seen[value] = evaluate(severity.params(s))
        return seen[value]

    at(severity.reference)
    result = {}
    for stage in at(0.0):
        lo, hi = 0.0, 1.0
        fails_at_identity, holds_everywhere = not at(lo)[stage].passed, at(hi)[stage].passed
        if not (fails_at_identity or holds_everywhere):
            for _ in range(steps):
                mid = (lo + hi) / 2
                if severity.value(mid) in (severity.value(lo), severity.value(hi)):
                    break  # integer grid: lo and hi are neighbours
                lo, hi = (mid, hi) if at(mid)[stage].passed else (lo, mid)
        check = at(0.0)[stage]
        width = abs(severity.value(hi) - severity.value(lo))
        result[stage] = Frontier(
            severity.condition,
            stage,
            check.metric,
            check.threshold,
            severity.param,
            breaking_value=None if holds_everywhere else severity.value(0.0 if fails_at_identity else hi),
            breaking_severity=None if holds_everywhere else (0.0 if fails_at_identity else hi),
            last_pass_value=None if fails_at_identity else severity.value(1.0 if holds_everywhere else lo),
            precision=0.0 if fails_at_identity or holds_everywhere else width / 2,
            reference_value=severity.value(severity.reference),
            reference_severity=severity.reference,
            evaluations=0,
            rule=check.rule,
        )
    for stage, f in result.items():  # every stage sees every evaluated point, its own and the others'
        f.evaluations, f.points = len(seen), _points(severity, seen, stage)
    return result


def _points(severity: Severity, seen: dict, stage: str) -> list[dict]:
    rows = [
        {
            "value": v,
            "severity": severity.of({severity.param: v}),
            "metric": checks[stage].value,
            "passed": checks[stage].passed,
        }
        for v, checks in seen.items()
    ]
    return sorted(rows, key=lambda r: r["severity"])


def sweep(severity: Severity, evaluate: Callable[[dict], Checks], points: int) -> list[tuple[float, Checks]]:
    """``evaluate`` on ``points`` evenly spaced severities from 0 to 1 (the dense check of a bisection)."""
    return [(i / (points - 1), evaluate(severity.params(i / (points - 1)))) for i in range(points)]


def figure(frontiers: dict[str, Frontier]) -> bytes:
    """PNG: one panel per stage, metric against the parameter (mild to severe), threshold and breaking point."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(frontiers), figsize=(4.2 * len(frontiers), 3.2), squeeze=False)
    for ax, f in zip(axes[0], frontiers.values(), strict=True):
        xs = [p["value"] for p in f.points]
        ax.plot(xs, [p["metric"] for p in f.points], "-", color="0.6", zorder=1)
        for p in f.points:
            ax.scatter(p["value"], p["metric"], color="tab:green" if p["passed"] else "tab:red", s=22, zorder=2)
        ax.axhline(f.threshold, color="k", ls="--", lw=1, label=f"threshold {f.threshold:g}")
        ax.axvline(f.reference_value, color="tab:blue", ls=":", lw=1, label=f"paper {_fmt(f.reference_value)}")
        if f.breaking_value is not None:
            ax.axvline(f.breaking_value, color="tab:red", lw=1.5, label=f"breaks at {_fmt(f.breaking_value)}")
        if xs and xs[0] > xs[-1]:
            ax.invert_xaxis()
        ax.set(title=f"{f.condition}: {f.stage}", xlabel=f"{f.param} (mild -> severe)", ylabel=f.metric)
        ax.legend(fontsize=7)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return buf.getvalue()
