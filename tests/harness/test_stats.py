import math

import numpy as np
import pytest

from cosplay_agents.harness.report.stats import (
    bootstrap_ci,
    student_t_cdf,
    student_t_quantile,
    summarize,
    t_ci,
    wilson_ci,
)

# Two-sided 95% critical values from published Student-t tables.
T_TABLE = {1: 12.7062, 2: 4.3027, 3: 3.1824, 5: 2.5706, 9: 2.2622, 15: 2.1314, 30: 2.0423}


@pytest.mark.parametrize(("df", "expected"), sorted(T_TABLE.items()))
def test_t_quantile_matches_table(df, expected):
    assert student_t_quantile(0.975, df) == pytest.approx(expected, abs=5e-5)


def test_t_cdf_symmetry_and_center():
    assert student_t_cdf(0.0, 7) == pytest.approx(0.5)
    assert student_t_cdf(-1.3, 4) == pytest.approx(1 - student_t_cdf(1.3, 4))
    assert student_t_quantile(0.025, 9) == pytest.approx(-student_t_quantile(0.975, 9))


def test_t_ci_hand_computed():
    # mean 2.5, s = sqrt(5/3), sem = s / 2, t_{0.975, 3} = 3.182446305
    summary = t_ci([1.0, 2.0, 3.0, 4.0])
    half = 3.182446305284263 * math.sqrt(5.0 / 3.0) / 2.0
    assert summary.mean == 2.5
    assert summary.n == 4
    assert summary.half_width == pytest.approx(half, rel=1e-9)
    assert (summary.low, summary.high) == pytest.approx((2.5 - half, 2.5 + half))


def test_t_ci_single_value_has_no_interval():
    summary = t_ci([7.0])
    assert summary.mean == 7.0 and math.isnan(summary.half_width)


def test_t_ci_constant_values_zero_width():
    assert t_ci([3.0, 3.0, 3.0]).half_width == 0.0


def test_bootstrap_seeded_and_sane():
    values = np.arange(20, dtype=float)
    a = bootstrap_ci(values, seed=3, resamples=2000)
    b = bootstrap_ci(values, seed=3, resamples=2000)
    assert a == b
    assert a.low < values.mean() < a.high
    assert a.method == "bootstrap"
    # For a symmetric sample the bootstrap interval is close to the t interval.
    assert a.half_width == pytest.approx(t_ci(values).half_width, rel=0.15)


def test_summarize_rejects_unknown_method():
    with pytest.raises(ValueError, match="unknown CI method"):
        summarize([1.0, 2.0], method="wilson")
    with pytest.raises(ValueError, match="no values"):
        t_ci([])


def test_wilson_three_wins_of_four_at_95_percent():
    # p = 0.75, n = 4, z = 1.959964, z^2 = 3.841459, z^2 / n = 0.960365:
    # centre = (0.75 + 3.841459 / 8) / 1.960365 = 1.230182 / 1.960365 = 0.627527
    # spread = 1.959964 * sqrt(0.75 * 0.25 / 4 + 3.841459 / 64) / 1.960365
    #        = 1.959964 * sqrt(0.046875 + 0.060023) / 1.960365 = 0.326886
    # so [0.300641, 0.954413], as percentages.
    s = wilson_ci([100.0, 100.0, 0.0, 100.0])
    assert (s.mean, s.n, s.method) == (75.0, 4, "wilson")
    assert (s.low, s.high) == pytest.approx((30.0641, 95.4413), abs=1e-3)
    assert s.half_width == pytest.approx((95.4413 - 30.0641) / 2, abs=1e-3)


def test_wilson_all_wins_keeps_a_lower_end_below_the_rate():
    # k = n = 4: the lower end is n / (n + z^2) = 4 / 7.841459 = 0.510109; the upper is 1.
    s = wilson_ci([100.0] * 4)
    assert s.low == pytest.approx(51.0109, abs=1e-3) and s.high == 100.0
    assert t_ci([100.0] * 4).half_width == 0.0  # what the t interval would claim instead
    none = wilson_ci([0.0] * 4)
    assert none.low == 0.0 and none.high == pytest.approx(100.0 - 51.0109, abs=1e-3)


def test_summarize_uses_wilson_for_rates_and_falls_back_for_other_values():
    assert summarize([0.0, 100.0, 100.0], "bootstrap", bounds=(0.0, 100.0), rate=True).method == (
        "wilson"
    )
    assert summarize([0.0, 50.0, 100.0], bounds=(0.0, 100.0), rate=True).method == "t"
    with pytest.raises(ValueError, match="must each be 0 or 100"):
        wilson_ci([0.0, 50.0])
    with pytest.raises(ValueError, match="unknown CI method"):
        summarize([0.0, 100.0], "exact", bounds=(0.0, 100.0), rate=True)
