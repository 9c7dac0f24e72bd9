"""Paired binary outcome statistics for clean-vs-degraded runs of the same tasks.

Each task is run twice, once on clean sensing and once degraded, so the two
success rates are correlated and only the discordant pairs carry information
about their difference.  This module gives

* :func:`tango_ci`: Tango's (1998) asymptotic score interval for a paired
  difference of proportions, and
* :func:`paired_outcomes`: the success rates, the change ``dSR`` with its Tango
  interval, the flip counts and both McNemar p-values, as a
  :class:`PairedOutcomes` record.

Which McNemar p-value agrees with the interval: the *uncorrected asymptotic*
one.  At ``D = 0`` the constrained MLE of the reverse-discordant probability is
``(n10 + n01) / (2 n)``, so Tango's score statistic reduces to
``Z(0) = (n10 - n01) / sqrt(n10 + n01)`` and ``Z(0)**2`` is exactly McNemar's
chi-square without continuity correction.  Because the interval is the set of
``D`` with ``|Z(D)| <= z``, for every table with at least one discordant pair
the interval excludes 0 if and only if ``mcnemar_asymptotic_p < 1 -
confidence`` (when ``|Z(0)| = z`` exactly, 0 is an end point and the p-value is
exactly ``1 - confidence``; with integer counts this does not occur at the
usual levels).  With no discordant pairs the p-value is 1 and the interval
``+-z**2 / (n + z**2)`` contains 0, so the two still agree.  The exact
(conditional binomial) McNemar test is more conservative and does not match the
interval: over all tables with n <= 30 at the 0.90, 0.95 and 0.99 levels it
never rejects where the interval contains 0, but the interval excludes 0 in
some tables (a few hundred per level) where the exact test does not reject.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["PairedOutcomes", "paired_outcomes", "tango_ci"]


def _shown(value: object) -> str:
    """repr of a value for error messages, with numpy scalars shown as plain Python values."""
    return repr(value.item() if isinstance(value, np.generic) else value)


def _check_count(name: str, value: object) -> int:
    """Return ``value`` as an int, or raise if it is not a non-negative integer count."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(
            f"{name} must be a non-negative integer count (int or numpy integer), "
            f"got {_shown(value)} of type {type(value).__name__}"
        )
    if value < 0:
        raise ValueError(f"{name} must be a non-negative integer count, got {int(value)}")
    return int(value)


def _check_confidence(confidence: object) -> float:
    """Return ``confidence`` as a float, or raise if it is not a number in (0, 1)."""
    if isinstance(confidence, (bool, np.bool_)) or not isinstance(confidence, numbers.Real):
        raise ValueError(f"confidence must be a real number in the open interval (0, 1), got {_shown(confidence)}")
    if not 0.0 < float(confidence) < 1.0:
        raise ValueError(f"confidence must be in the open interval (0, 1), got {_shown(confidence)}")
    return float(confidence)


def _score_variance(n10: int, n01: int, n: int, d: float) -> float:
    """Var(n10 - n01) / n under H0: Delta = d: 2q + d(1 - d), q Tango's constrained MLE."""
    a = 2.0 * n
    b = -n10 - n01 + (2.0 * n - n10 + n01) * d
    c = -n01 * d * (1.0 - d)
    root_disc = math.sqrt(max(b * b - 4.0 * a * c, 0.0))
    # Larger root of a q^2 + b q + c = 0, in the form that avoids cancellation.
    q = (-b + root_disc) / (2.0 * a) if b <= 0.0 else -2.0 * c / (b + root_disc)
    return max(2.0 * q + d * (1.0 - d), 0.0)


def tango_ci(n10: int, n01: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Tango's (1998) score confidence interval for the paired difference (n10 - n01) / n.

    ``n10`` counts pairs with (first success, second failure), ``n01`` the reverse and
    ``n`` all pairs, so the interval is for P(first succeeds) - P(second succeeds).
    """
    n10 = _check_count("n10", n10)
    n01 = _check_count("n01", n01)
    n = _check_count("n", n)
    confidence = _check_confidence(confidence)
    if n == 0:
        raise ValueError("n must be at least 1 (the number of pairs), got 0")
    if n10 + n01 > n:
        raise ValueError(
            f"n10 + n01 = {n10} + {n01} = {n10 + n01} exceeds n = {n}; "
            "the discordant counts must sum to at most the number of pairs"
        )

    from scipy.optimize import brentq
    from scipy.stats import norm

    z = float(norm.ppf(0.5 + confidence / 2.0))
    z2 = z * z
    if n10 == 0 and n01 == 0:
        half = z2 / (n + z2)
        return (-half, half)
    # All pairs in one discordant cell: the variance vanishes at the estimate +-1,
    # and Z(D) = +-sqrt(n (1 -+ D) / (1 +- D)) gives the other limit in closed form.
    if n10 == n:
        return ((n - z2) / (n + z2), 1.0)
    if n01 == n:
        return (-1.0, -(n - z2) / (n + z2))

    # Z(D) = +-z multiplied through by the (positive) denominator: these are finite
    # and continuous on [-1, 1], have the sign of Z(D) -+ z, and the variance is
    # positive at the estimate, so each has one sign change on its bracket.
    def lower_eq(d: float) -> float:
        return n10 - n01 - n * d - z * math.sqrt(n * _score_variance(n10, n01, n, d))

    def upper_eq(d: float) -> float:
        return n10 - n01 - n * d + z * math.sqrt(n * _score_variance(n10, n01, n, d))

    estimate = (n10 - n01) / n
    lower = brentq(lower_eq, -1.0, estimate, xtol=1e-13, rtol=4 * np.finfo(float).eps)
    upper = brentq(upper_eq, estimate, 1.0, xtol=1e-13, rtol=4 * np.finfo(float).eps)
    return (float(lower), float(upper))


@dataclass(frozen=True)
class PairedOutcomes:
    """Clean-vs-degraded summary of paired binary outcomes; ``dsr`` is degraded minus clean."""

    n: int
    sr_clean: float
    sr_degraded: float
    dsr: float
    ci_low: float
    ci_high: float
    down_flips: int
    up_flips: int
    mcnemar_exact_p: float
    mcnemar_asymptotic_p: float
    confidence: float

    def to_dict(self) -> dict[str, int | float]:
        """The fields as plain Python ints and floats, ready for ``json.dumps``."""
        return {
            key: int(value) if key in ("n", "down_flips", "up_flips") else float(value)
            for key, value in asdict(self).items()
        }


def _as_outcomes(name: str, values: object) -> list[bool]:
    """Validate a 1-D sequence of booleans or 0/1 integers and return it as bools."""
    if isinstance(values, np.ndarray):
        if values.ndim != 1:
            raise ValueError(f"{name} must be one-dimensional, got an array of shape {values.shape}")
    elif not isinstance(values, Sequence) or isinstance(values, (str, bytes)):
        raise ValueError(f"{name} must be a list, tuple or numpy array of booleans or 0/1, got {type(values).__name__}")
    out = []
    for i, v in enumerate(values):
        if isinstance(v, (bool, np.bool_)):
            out.append(bool(v))
        elif isinstance(v, (int, np.integer)) and v in (0, 1):
            out.append(v == 1)
        else:
            raise ValueError(f"{name}[{i}] = {_shown(v)} is not a boolean or 0/1")
    return out


def paired_outcomes(
    clean: Sequence[bool | int] | np.ndarray,
    degraded: Sequence[bool | int] | np.ndarray,
    confidence: float = 0.95,
) -> PairedOutcomes:
    """Summarise paired task outcomes: success rates, dSR with its Tango interval, McNemar tests.

    ``clean[i]`` and ``degraded[i]`` are the outcomes of task ``i`` under each condition.
    """
    confidence = _check_confidence(confidence)
    c = _as_outcomes("clean", clean)
    d = _as_outcomes("degraded", degraded)
    if len(c) != len(d):
        raise ValueError(f"clean and degraded must have equal length (one outcome per task), got {len(c)} and {len(d)}")
    if not c:
        raise ValueError("clean and degraded are empty; at least one paired outcome is needed")

    from scipy.stats import binom, chi2

    n = len(c)
    down = sum(1 for ci, di in zip(c, d, strict=True) if ci and not di)
    up = sum(1 for ci, di in zip(c, d, strict=True) if di and not ci)
    discordant = down + up
    if discordant:
        # Two-sided exact test of down ~ Binomial(discordant, 1/2): twice the smaller tail.
        exact_p = min(1.0, 2.0 * float(binom.cdf(min(down, up), discordant, 0.5)))
        asymptotic_p = float(chi2.sf((down - up) ** 2 / discordant, 1))
    else:
        exact_p = asymptotic_p = 1.0
    # dSR = (up - down) / n, so degraded plays "first" in Tango's orientation.
    low, high = tango_ci(up, down, n, confidence)
    return PairedOutcomes(
        n=n,
        sr_clean=sum(c) / n,
        sr_degraded=sum(d) / n,
        dsr=(up - down) / n,
        ci_low=low,
        ci_high=high,
        down_flips=down,
        up_flips=up,
        mcnemar_exact_p=exact_p,
        mcnemar_asymptotic_p=asymptotic_p,
        confidence=confidence,
    )
