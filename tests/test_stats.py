"""Tests for pytest_wmrobust.stats: Tango's paired score interval and paired outcome summaries."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import binomtest, norm

from pytest_wmrobust.stats import PairedOutcomes, paired_outcomes, tango_ci

Z95 = 1.959963984540054


def _outcomes(both: int, down: int, up: int, neither: int) -> tuple[list[int], list[int]]:
    """Clean/degraded 0-1 lists with the given cell counts (down = clean 1 -> degraded 0)."""
    clean = [1] * both + [1] * down + [0] * up + [0] * neither
    degraded = [1] * both + [0] * down + [1] * up + [0] * neither
    return clean, degraded


# --------------------------------------------------------------------------------------
# Independent brute force: invert the score test on a grid.  The constrained MLE of the
# reverse-discordant probability is found by bisection on the derivative of the profile
# log-likelihood  n10 log(q + D) + n01 log q + n00' log(1 - 2q - D)  over its feasible
# interval (not from the quadratic the module solves), and the limits are the extreme
# grid points where |Z(D)| <= z.
# --------------------------------------------------------------------------------------


def _constrained_q(n10: int, n01: int, n: int, d: np.ndarray) -> np.ndarray:
    rest = n - n10 - n01
    lo = np.maximum(0.0, -d)
    hi = (1.0 - d) / 2.0
    for _ in range(64):
        q = (lo + hi) / 2.0
        score = np.zeros_like(q)
        if n10:
            score += n10 / (q + d)
        if n01:
            score += n01 / q
        if rest:
            score -= 2.0 * rest / (1.0 - 2.0 * q - d)
        lo = np.where(score > 0, q, lo)
        hi = np.where(score > 0, hi, q)
    return (lo + hi) / 2.0


def _score_z(n10: int, n01: int, n: int, d: np.ndarray) -> np.ndarray:
    q = _constrained_q(n10, n01, n, d)
    p10 = q + d
    return (n10 - n01 - n * d) / np.sqrt(n * (p10 + q - d * d))


GRID = 10_000
STEP = 2.0 / GRID
D_GRID = -1.0 + (np.arange(GRID) + 0.5) * STEP  # open grid, avoids D = 0 and D = +-1


def _brute_force_limits(n10: int, n01: int, n: int, confidence: float) -> tuple[float, float]:
    z = norm.ppf(0.5 + confidence / 2.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        accepted = np.abs(_score_z(n10, n01, n, D_GRID)) <= z
    idx = np.flatnonzero(accepted)
    assert idx.size > 0
    # The acceptance region is one run of grid points: Z is monotone in D.
    assert idx[-1] - idx[0] + 1 == idx.size, (n10, n01, n)
    return float(D_GRID[idx[0]]), float(D_GRID[idx[-1]])


def _assert_matches_brute_force(n10: int, n01: int, n: int, confidence: float) -> None:
    low, high = tango_ci(n10, n01, n, confidence)
    bf_low, bf_high = _brute_force_limits(n10, n01, n, confidence)
    # The first accepted grid point lies within one step above the true lower limit,
    # the last accepted one within one step below the true upper limit.
    assert bf_low - STEP - 1e-9 <= low <= bf_low + 1e-9, (n10, n01, n, low, bf_low)
    assert bf_high - 1e-9 <= high <= bf_high + STEP + 1e-9, (n10, n01, n, high, bf_high)


# --------------------------------------------------------------------------------------
# Published values
# --------------------------------------------------------------------------------------


def test_published_bentur_2009_tango_example() -> None:
    # Airway hyper-responsiveness before/after stem cell transplantation (Bentur et al.
    # 2009), table (a, b, c, d) = (1, 1, 7, 12), n = 21, difference (b - c) / n = -0.2857.
    # Tango interval (-0.517, -0.026) as published to 3 decimals in Fagerland, Lydersen &
    # Laake (2014, Stat Med 33:2850) and the project's method notes; the 4-decimal values
    # below are this implementation's, confirmed by the grid brute force further down.
    low, high = tango_ci(1, 7, 21)
    assert (round(low, 3), round(high, 3)) == (-0.517, -0.026)
    assert (round(low, 4), round(high, 4)) == (-0.5172, -0.0260)
    _assert_matches_brute_force(1, 7, 21, 0.95)


def test_published_cavo_2012_tango_example() -> None:
    # Complete response before/after consolidation therapy (Cavo et al. 2012), table
    # [[59, 6], [16, 80]], n = 161: estimate -0.0621, Tango asymptotic score 95% CI
    # (-0.1240, -0.0054).  Source: the R package contingencytables (Fagerland, Lydersen &
    # Laake, "Statistical Analysis of Contingency Tables", ch. 8), its test suite output
    # of Tango_asymptotic_score_CI_paired_2x2(cavo_2012).
    low, high = tango_ci(6, 16, 161)
    assert (round(low, 4), round(high, 4)) == (-0.1240, -0.0054)


def test_published_cavo_2012_through_paired_outcomes() -> None:
    # Same table with "first" = degraded: up_flips = 6, down_flips = 16.  The same
    # contingencytables test suite gives McNemar asymptotic P = 0.033006 (Z = -2.132) and
    # McNemar exact conditional P = 0.052479 for this table.
    clean, degraded = _outcomes(both=59, down=16, up=6, neither=80)
    res = paired_outcomes(clean, degraded)
    assert res.n == 161
    assert round(res.dsr, 4) == -0.0621
    assert (round(res.ci_low, 4), round(res.ci_high, 4)) == (-0.1240, -0.0054)
    assert round(res.mcnemar_asymptotic_p, 6) == 0.033006
    assert round(res.mcnemar_exact_p, 6) == 0.052479


# --------------------------------------------------------------------------------------
# Edge cases
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2, 5, 21, 1000])
@pytest.mark.parametrize("confidence", [0.8, 0.95, 0.999])
def test_no_discordant_pairs_closed_form(n: int, confidence: float) -> None:
    z2 = norm.ppf(0.5 + confidence / 2.0) ** 2
    low, high = tango_ci(0, 0, n, confidence)
    assert low == pytest.approx(-z2 / (n + z2), abs=1e-12)
    assert high == pytest.approx(z2 / (n + z2), abs=1e-12)


def test_no_discordant_pairs_95_literal() -> None:
    z2 = Z95**2
    assert tango_ci(0, 0, 10) == pytest.approx((-z2 / (10 + z2), z2 / (10 + z2)), abs=1e-9)


@pytest.mark.parametrize("n", [1, 2, 3, 7, 50, 400])
def test_all_first_successes_upper_is_one(n: int) -> None:
    low, high = tango_ci(n, 0, n)
    assert high == 1.0
    assert -1.0 <= low < 1.0
    z2 = Z95**2
    assert low == pytest.approx((n - z2) / (n + z2), abs=1e-9)
    _assert_matches_brute_force(n, 0, n, 0.95)


@pytest.mark.parametrize("n", [1, 2, 3, 7, 50, 400])
def test_all_second_successes_lower_is_minus_one(n: int) -> None:
    low, high = tango_ci(0, n, n)
    assert low == -1.0
    assert -1.0 < high <= 1.0
    _assert_matches_brute_force(0, n, n, 0.95)


@pytest.mark.parametrize(
    "n10, n01, n",
    [
        (1, 0, 1),
        (0, 1, 1),
        (0, 0, 1),  # n = 1
        (1, 0, 2),
        (0, 1, 2),
        (1, 1, 2),
        (2, 0, 2),
        (3, 0, 10),
        (0, 3, 10),  # one discordant cell empty
        (4, 6, 10),
        (9, 1, 10),
        (1, 9, 10),  # all pairs discordant
        (0, 1, 500),
        (1, 0, 500),
        (499, 0, 500),
        (0, 499, 500),
        (250, 250, 500),
        (1, 1, 1000),
    ],
)
def test_edge_tables_valid_and_match_brute_force(n10: int, n01: int, n: int) -> None:
    low, high = tango_ci(n10, n01, n)
    assert math.isfinite(low) and math.isfinite(high)
    assert -1.0 <= low <= (n10 - n01) / n <= high <= 1.0
    _assert_matches_brute_force(n10, n01, n, 0.95)


def test_all_small_tables_match_brute_force() -> None:
    for n in range(1, 7):
        for n10 in range(n + 1):
            for n01 in range(n + 1 - n10):
                _assert_matches_brute_force(n10, n01, n, 0.95)


def test_random_tables_match_brute_force() -> None:
    rng = np.random.default_rng(20240607)
    for _ in range(40):
        n = int(rng.integers(1, 400))
        n10 = int(rng.integers(0, n + 1))
        n01 = int(rng.integers(0, n - n10 + 1))
        confidence = float(rng.choice([0.8, 0.9, 0.95, 0.99]))
        _assert_matches_brute_force(n10, n01, n, confidence)


def test_accepts_numpy_integer_counts() -> None:
    expected = tango_ci(1, 7, 21)
    assert tango_ci(np.int64(1), np.int32(7), np.uint8(21)) == expected
    assert tango_ci(1, 7, 21, confidence=np.float64(0.95)) == expected


# --------------------------------------------------------------------------------------
# Invalid input
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "args, match",
    [
        ((-1, 0, 5), r"n10 must be a non-negative integer count, got -1"),
        ((0, -2, 5), r"n01 must be a non-negative integer count, got -2"),
        ((0, 0, -3), r"n must be a non-negative integer count, got -3"),
        ((2.5, 0, 5), r"n10 must be a non-negative integer count .*got 2\.5"),
        ((1, 3.0, 5), r"n01 must be a non-negative integer count .*got 3\.0"),
        ((1, 1, "5"), r"n must be a non-negative integer count .*got '5'"),
        ((True, 0, 5), r"n10 must be a non-negative integer count .*got True .*bool"),
        ((0, np.bool_(True), 5), r"n01 must be a non-negative integer count .*got .*True"),
        ((0, 0, None), r"n must be a non-negative integer count .*got None"),
        ((3, 4, 6), r"n10 \+ n01 = 3 \+ 4 = 7 exceeds n = 6"),
        ((0, 0, 0), r"n must be at least 1 .*got 0"),
    ],
)
def test_tango_ci_rejects_bad_counts(args: tuple, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        tango_ci(*args)


@pytest.mark.parametrize(
    "confidence, shown",
    [
        (0.0, "0.0"),
        (1.0, "1.0"),
        (1.5, "1.5"),
        (-0.1, "-0.1"),
        (float("nan"), "nan"),
        (True, "True"),
        ("0.95", "'0.95'"),
    ],
)
def test_tango_ci_rejects_bad_confidence(confidence: object, shown: str) -> None:
    with pytest.raises(ValueError, match=rf"confidence must be .*\(0, 1\), got {shown}"):
        tango_ci(1, 1, 5, confidence)


def test_paired_outcomes_rejects_unequal_length() -> None:
    with pytest.raises(ValueError, match=r"equal length .*got 3 and 2"):
        paired_outcomes([1, 0, 1], [1, 0])


def test_paired_outcomes_rejects_empty() -> None:
    with pytest.raises(ValueError, match=r"empty"):
        paired_outcomes([], [])
    with pytest.raises(ValueError, match=r"empty"):
        paired_outcomes(np.array([], dtype=bool), np.array([], dtype=bool))


@pytest.mark.parametrize(
    "clean, degraded, match",
    [
        ([1, 2, 0], [1, 1, 0], r"clean\[1\] = 2 is not a boolean or 0/1"),
        ([1, 0, 0], [1, 0, 0.5], r"degraded\[2\] = 0\.5 is not a boolean or 0/1"),
        ([1, 0], [1.0, 0], r"degraded\[0\] = 1\.0 is not a boolean or 0/1"),
        ([None, 1], [1, 1], r"clean\[0\] = None is not a boolean or 0/1"),
        (("1", "0"), (1, 0), r"clean\[0\] = '1' is not a boolean or 0/1"),
        ([1, 0], np.array([1, -1]), r"degraded\[1\] = -1 is not a boolean or 0/1"),
        ("10", [1, 0], r"clean must be a list, tuple or numpy array .*got str"),
        ([1, 0], {1, 0}, r"degraded must be a list, tuple or numpy array .*got set"),
        (np.ones((2, 2), dtype=bool), [1, 0], r"clean must be one-dimensional.*\(2, 2\)"),
    ],
)
def test_paired_outcomes_rejects_bad_values(clean: object, degraded: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        paired_outcomes(clean, degraded)


def test_paired_outcomes_rejects_bad_confidence() -> None:
    with pytest.raises(ValueError, match=r"confidence must be .*got 95"):
        paired_outcomes([1, 0], [1, 1], confidence=95)


# --------------------------------------------------------------------------------------
# Properties
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("n10, n01, n", [(1, 7, 21), (0, 3, 10), (5, 0, 5), (12, 30, 200), (0, 0, 4)])
def test_swapping_counts_negates_and_swaps_limits(n10: int, n01: int, n: int) -> None:
    low, high = tango_ci(n10, n01, n)
    sw_low, sw_high = tango_ci(n01, n10, n)
    assert sw_low == pytest.approx(-high, abs=1e-10)
    assert sw_high == pytest.approx(-low, abs=1e-10)


@pytest.mark.parametrize("n10, n01, n", [(1, 7, 21), (0, 0, 3), (4, 0, 4), (0, 2, 9), (30, 10, 300)])
def test_higher_confidence_gives_wider_nested_interval(n10: int, n01: int, n: int) -> None:
    previous = None
    for confidence in (0.5, 0.8, 0.9, 0.95, 0.99, 0.999):
        low, high = tango_ci(n10, n01, n, confidence)
        if previous is not None:
            assert low <= previous[0] and high >= previous[1]
            assert high - low > previous[1] - previous[0]
        previous = (low, high)


@st.composite
def count_triples(draw: st.DrawFn) -> tuple[int, int, int]:
    n = draw(st.integers(min_value=1, max_value=2000))
    n10 = draw(st.integers(min_value=0, max_value=n))
    n01 = draw(st.integers(min_value=0, max_value=n - n10))
    return n10, n01, n


@settings(max_examples=150, deadline=None)
@given(counts=count_triples(), confidence=st.floats(min_value=0.5, max_value=0.9999))
def test_tango_ci_properties(counts: tuple[int, int, int], confidence: float) -> None:
    n10, n01, n = counts
    low, high = tango_ci(n10, n01, n, confidence)
    estimate = (n10 - n01) / n
    assert math.isfinite(low) and math.isfinite(high)
    assert -1.0 <= low <= estimate <= high <= 1.0
    assert low < high
    sw_low, sw_high = tango_ci(n01, n10, n, confidence)
    assert sw_low == pytest.approx(-high, abs=1e-9) and sw_high == pytest.approx(-low, abs=1e-9)
    # Interior limits solve Z(L) = +z and Z(U) = -z, checked with the independent Z.
    z = norm.ppf(0.5 + confidence / 2.0)
    if n10 + n01 > 0:
        for limit, target in ((low, z), (high, -z)):
            if -1.0 < limit < 1.0:
                assert float(_score_z(n10, n01, n, np.array([limit]))[0]) == pytest.approx(target, abs=1e-6)


# --------------------------------------------------------------------------------------
# paired_outcomes
# --------------------------------------------------------------------------------------


def test_paired_outcomes_hand_example() -> None:
    clean = [1, 1, 1, 0, 0, 1, 0, 1]
    degraded = [1, 0, 0, 0, 1, 1, 0, 0]
    res = paired_outcomes(clean, degraded)
    assert res.n == 8
    assert res.down_flips == 3  # positions 1, 2, 7
    assert res.up_flips == 1  # position 4
    assert res.sr_clean == 5 / 8
    assert res.sr_degraded == 3 / 8
    assert res.dsr == -0.25 == res.sr_degraded - res.sr_clean
    # dSR = (up - down) / n: degraded is Tango's "first".
    assert (res.ci_low, res.ci_high) == tango_ci(1, 3, 8)
    assert res.ci_low <= res.dsr <= res.ci_high
    assert res.mcnemar_exact_p == pytest.approx(binomtest(3, 4, 0.5).pvalue, rel=1e-12)
    assert res.mcnemar_asymptotic_p == pytest.approx(0.3173105078629141, rel=1e-9)  # chi2 = 1
    assert res.confidence == 0.95


def test_paired_outcomes_input_types_agree() -> None:
    clean = [True, True, False, True, False, False]
    degraded = [True, False, True, False, False, False]
    expected = paired_outcomes(clean, degraded, confidence=0.9)
    assert paired_outcomes(tuple(clean), tuple(degraded), confidence=0.9) == expected
    assert paired_outcomes(np.array(clean), np.array(degraded), confidence=0.9) == expected
    as_ints = [int(x) for x in degraded]
    assert paired_outcomes(np.array(clean, dtype=np.int8), as_ints, 0.9) == expected
    assert paired_outcomes([np.bool_(x) for x in clean], degraded, 0.9) == expected


def test_paired_outcomes_no_discordant_pairs() -> None:
    res = paired_outcomes([1, 0, 1, 1], [1, 0, 1, 1])
    assert res.dsr == 0.0
    assert res.mcnemar_exact_p == 1.0 and res.mcnemar_asymptotic_p == 1.0
    assert (res.ci_low, res.ci_high) == tango_ci(0, 0, 4)


def test_paired_outcomes_is_frozen_and_json_ready() -> None:
    res = paired_outcomes(np.array([1, 1, 0, 1]), np.array([0, 1, 0, 0]))
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.dsr = 0.0  # type: ignore[misc]
    d = res.to_dict()
    assert set(d) == {f.name for f in dataclasses.fields(PairedOutcomes)}
    for key in ("n", "down_flips", "up_flips"):
        assert type(d[key]) is int
    for key in set(d) - {"n", "down_flips", "up_flips"}:
        assert type(d[key]) is float
    assert json.loads(json.dumps(d)) == d


def test_mcnemar_exact_matches_scipy_binomtest() -> None:
    for down in range(0, 26):
        for up in range(0, 26):
            if down + up == 0:
                continue
            clean, degraded = _outcomes(both=2, down=down, up=up, neither=1)
            res = paired_outcomes(clean, degraded)
            expected = binomtest(down, down + up, 0.5, alternative="two-sided").pvalue
            assert res.mcnemar_exact_p == pytest.approx(expected, rel=1e-10, abs=1e-300)


# --------------------------------------------------------------------------------------
# McNemar / Tango agreement
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("confidence", [0.9, 0.95, 0.99])
def test_tango_excludes_zero_iff_uncorrected_mcnemar_rejects(confidence: float) -> None:
    """Over every table with n <= 30: 0 is outside the interval <=> asymptotic p < alpha."""
    alpha = 1.0 - confidence
    z2 = norm.ppf(0.5 + confidence / 2.0) ** 2
    exact_only_rejects = tango_only_excludes = 0
    for n in range(1, 31):
        for down in range(n + 1):
            for up in range(n + 1 - down):
                clean, degraded = _outcomes(both=n - down - up, down=down, up=up, neither=0)
                res = paired_outcomes(clean, degraded, confidence)
                excludes_zero = res.ci_low > 0.0 or res.ci_high < 0.0
                assert excludes_zero == (res.mcnemar_asymptotic_p < alpha), (n, down, up)
                if down + up:
                    # Z(0)^2 is McNemar's uncorrected chi-square, never on the boundary here.
                    assert abs((down - up) ** 2 / (down + up) - z2) > 1e-3
                exact_rejects = res.mcnemar_exact_p < alpha
                exact_only_rejects += exact_rejects and not excludes_zero
                tango_only_excludes += excludes_zero and not exact_rejects
    # The exact test does not match the interval; here it is only ever more conservative.
    assert exact_only_rejects == 0
    assert tango_only_excludes > 0
