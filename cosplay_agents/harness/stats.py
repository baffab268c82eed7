"""Means and 95% confidence intervals over evaluation episodes.

The paper reports ``mean +- half-width`` of a Student-t interval over evaluation rollouts.
The t quantile is computed here (regularised incomplete beta by continued fraction, then
bisection) so the core install needs no scipy; the tests check it against published table
values. A percentile bootstrap with a seeded generator is available as an option.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["Summary", "bootstrap_ci", "student_t_cdf", "student_t_quantile", "summarize", "t_ci"]


def _betacf(a: float, b: float, x: float) -> float:
    """Continued fraction of the incomplete beta function (modified Lentz)."""
    tiny, eps = 1e-300, 1e-15
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 400):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < eps:
            break
    return h


def _betainc(a: float, b: float, x: float) -> float:
    """Regularised incomplete beta ``I_x(a, b)``."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    log_front = (
        math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x)
    )
    if x < (a + 1.0) / (a + b + 2.0):
        return math.exp(log_front) * _betacf(a, b, x) / a
    return 1.0 - math.exp(log_front) * _betacf(b, a, 1.0 - x) / b


def student_t_cdf(t: float, df: float) -> float:
    """CDF of Student's t distribution with ``df`` degrees of freedom."""
    if df <= 0:
        raise ValueError(f"degrees of freedom must be positive, got {df}")
    tail = 0.5 * _betainc(df / 2.0, 0.5, df / (df + t * t))
    return 1.0 - tail if t >= 0 else tail


def student_t_quantile(p: float, df: float) -> float:
    """Inverse CDF: the ``t`` with ``P(T <= t) = p`` (bisection to machine precision)."""
    if not 0.0 < p < 1.0:
        raise ValueError(f"p must lie in (0, 1), got {p}")
    if p < 0.5:
        return -student_t_quantile(1.0 - p, df)
    lo, hi = 0.0, 1.0
    while student_t_cdf(hi, df) < p:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if student_t_cdf(mid, df) < p:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-13 * max(1.0, hi):
            break
    return 0.5 * (lo + hi)


@dataclass(frozen=True)
class Summary:
    """Mean of ``n`` values with a confidence interval ``[low, high]``.

    ``half_width`` is what the paper prints after ``+-``; for a bootstrap interval (which
    need not be symmetric) it is half the interval's width. With fewer than two values the
    interval is undefined and ``half_width`` is ``nan``.
    """

    mean: float
    half_width: float
    low: float
    high: float
    n: int
    method: str = "t"


def t_ci(values: Sequence[float], confidence: float = 0.95) -> Summary:
    """Student-t interval: ``mean +- t_{(1+c)/2, n-1} * s / sqrt(n)`` with ``s`` the sample sd."""
    x = np.asarray(values, dtype=float)
    n = int(x.size)
    if n == 0:
        raise ValueError("no values to summarise")
    mean = float(x.mean())
    if n < 2:
        return Summary(mean, math.nan, math.nan, math.nan, n, "t")
    sem = float(x.std(ddof=1)) / math.sqrt(n)
    half = student_t_quantile(0.5 + confidence / 2.0, n - 1) * sem
    return Summary(mean, half, mean - half, mean + half, n, "t")


def bootstrap_ci(
    values: Sequence[float], confidence: float = 0.95, resamples: int = 10_000, seed: int = 0
) -> Summary:
    """Percentile bootstrap interval of the mean, from a generator seeded with ``seed``."""
    x = np.asarray(values, dtype=float)
    n = int(x.size)
    if n == 0:
        raise ValueError("no values to summarise")
    mean = float(x.mean())
    if n < 2:
        return Summary(mean, math.nan, math.nan, math.nan, n, "bootstrap")
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, n, size=(resamples, n))].mean(axis=1)
    alpha = (1.0 - confidence) / 2.0
    low, high = (float(v) for v in np.quantile(means, [alpha, 1.0 - alpha]))
    return Summary(mean, (high - low) / 2.0, low, high, n, "bootstrap")


def summarize(values: Sequence[float], method: str = "t", seed: int = 0) -> Summary:
    """Dispatch to :func:`t_ci` (``"t"``) or :func:`bootstrap_ci` (``"bootstrap"``)."""
    if method == "t":
        return t_ci(values)
    if method == "bootstrap":
        return bootstrap_ci(values, seed=seed)
    raise ValueError(f"unknown CI method {method!r}; accepted: t, bootstrap")
