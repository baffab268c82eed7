"""Means and 95% confidence intervals over evaluation episodes, kept inside the possible range.

The paper reports ``mean +- half-width`` of a Student-t interval over evaluation rollouts; a
seeded percentile bootstrap is the option. Both come from :mod:`scipy.stats` (the t quantile
and :func:`scipy.stats.bootstrap`), not hand-written numerics.

An interval is clipped to the metric's possible range (a win rate lies in [0, 100] %, supply
centres in [0, 34], a score that cannot be negative in [0, inf)): with n = 2 and win rates 0
and 100 the t interval is 50 +- 635, which claims rates nobody can have; clipped it is the
honest [0, 100], meaning "unknown". The range is given per game next to the metric's
definition (:mod:`cosplay_agents.harness.games`). A range that some value breaks (a run with
an illegal-move penalty, say) is ignored rather than trusted, so clipping never hides data.
Fewer than :data:`FEW_EPISODES` values still give a cell, flagged (:attr:`Summary.few`).

A win rate is a proportion (each episode is a win, 100, or not, 0), and for proportions the
t interval and the percentile bootstrap both fail where it matters: at 4 wins of 4 each has
width zero, claiming certainty from four games. :func:`wilson_ci` (the Wilson score interval)
never does, stays inside [0, 100] % by construction and keeps close to its nominal coverage at
small n, so :func:`summarize` uses it for every metric marked as a rate, whatever ``method``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "FEW_EPISODES",
    "Bounds",
    "Summary",
    "bootstrap_ci",
    "student_t_cdf",
    "student_t_quantile",
    "summarize",
    "t_ci",
    "wilson_ci",
]

#: Below this many episodes an interval is shown but flagged: with n = 2 the t quantile is
#: 12.7 (one degree of freedom), so the interval says little beyond the range itself.
FEW_EPISODES = 3

#: A metric's possible range ``(low, high)``; ``None`` on a side means unbounded there.
Bounds = tuple[float | None, float | None]

_UNBOUNDED: Bounds = (None, None)


def student_t_cdf(t: float, df: float) -> float:
    """CDF of Student's t distribution with ``df`` degrees of freedom (scipy)."""
    if df <= 0:
        raise ValueError(f"degrees of freedom must be positive, got {df}")
    from scipy import stats  # about a second to import; only summarising pays for it

    return float(stats.t.cdf(t, df))


def student_t_quantile(p: float, df: float) -> float:
    """Inverse CDF: the ``t`` with ``P(T <= t) = p`` (scipy)."""
    if not 0.0 < p < 1.0:
        raise ValueError(f"p must lie in (0, 1), got {p}")
    if df <= 0:
        raise ValueError(f"degrees of freedom must be positive, got {df}")
    from scipy import stats  # about a second to import; only summarising pays for it

    return float(stats.t.ppf(p, df))


@dataclass(frozen=True)
class Summary:
    """Mean of ``n`` values with a confidence interval ``[low, high]``.

    ``half_width`` is what the paper prints after ``+-``: the unclipped t half-width, or half
    the width of a bootstrap interval (which need not be symmetric). ``low`` and ``high`` are
    the interval after clipping to the metric's range; ``clipped`` says whether that changed
    them, in which case a table prints ``[low, high]`` instead of ``+- half_width``. With fewer
    than two values the interval is undefined and ``half_width`` is ``nan``.
    """

    mean: float
    half_width: float
    low: float
    high: float
    n: int
    method: str = "t"
    clipped: bool = False

    @property
    def few(self) -> bool:
        """Whether the interval rests on fewer than :data:`FEW_EPISODES` values (flagged)."""
        return self.n < FEW_EPISODES


def _clip(summary: Summary, values: np.ndarray, bounds: Bounds) -> Summary:
    """``summary`` with its interval inside ``bounds``, if every value respects them."""
    lo, hi = bounds
    lo_f = -math.inf if lo is None else float(lo)
    hi_f = math.inf if hi is None else float(hi)
    if math.isnan(summary.half_width) or values.min() < lo_f or values.max() > hi_f:
        return summary
    low, high = max(summary.low, lo_f), min(summary.high, hi_f)
    if (low, high) == (summary.low, summary.high):
        return summary
    return Summary(summary.mean, summary.half_width, low, high, summary.n, summary.method, True)


def _values(values: Sequence[float]) -> np.ndarray:
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        raise ValueError("no values to summarise")
    return x


def t_ci(values: Sequence[float], confidence: float = 0.95, bounds: Bounds = _UNBOUNDED) -> Summary:
    """Student-t interval ``mean +- t_{(1+c)/2, n-1} * s / sqrt(n)``, clipped to ``bounds``."""
    x = _values(values)
    n, mean = int(x.size), float(x.mean())
    if n < 2:
        return Summary(mean, math.nan, math.nan, math.nan, n, "t")
    sem = float(x.std(ddof=1)) / math.sqrt(n)
    half = student_t_quantile(0.5 + confidence / 2.0, n - 1) * sem
    return _clip(Summary(mean, half, mean - half, mean + half, n, "t"), x, bounds)


def bootstrap_ci(
    values: Sequence[float],
    confidence: float = 0.95,
    resamples: int = 10_000,
    seed: int = 0,
    bounds: Bounds = _UNBOUNDED,
) -> Summary:
    """Percentile bootstrap interval of the mean (:func:`scipy.stats.bootstrap`), seeded."""
    x = _values(values)
    n, mean = int(x.size), float(x.mean())
    if n < 2:
        return Summary(mean, math.nan, math.nan, math.nan, n, "bootstrap")
    if float(np.ptp(x)) == 0.0:  # every resample has the same mean; scipy warns on this
        return Summary(mean, 0.0, mean, mean, n, "bootstrap")
    from scipy import stats  # about a second to import; only summarising pays for it

    result = stats.bootstrap(
        (x,),
        np.mean,
        confidence_level=confidence,
        n_resamples=resamples,
        method="percentile",
        rng=np.random.default_rng(seed),
    )
    low, high = float(result.confidence_interval.low), float(result.confidence_interval.high)
    return _clip(Summary(mean, (high - low) / 2.0, low, high, n, "bootstrap"), x, bounds)


def _normal_quantile(p: float) -> float:
    from scipy import stats  # about a second to import; only summarising pays for it

    return float(stats.norm.ppf(p))


def wilson_ci(
    values: Sequence[float], confidence: float = 0.95, bounds: Bounds = (0.0, 100.0)
) -> Summary:
    """Wilson score interval of a rate whose values are each ``bounds[0]`` (loss) or ``bounds[1]``.

    With ``k`` wins in ``n``, ``p = k / n`` and ``z`` the normal ``(1 + c) / 2`` quantile, the
    interval is ``(p + z^2/2n +- z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)``, scaled onto
    ``bounds``. It is not symmetric about ``p``, so ``half_width`` is half its width and tables
    print its ends. At ``k = 0`` or ``k = n`` one end is exactly the bound (set so, rather than
    left to rounding). One value gives no interval (``nan``), as in :func:`t_ci`, so every
    metric's single-episode cell reads the same.

    Raises:
        ValueError: a bound is missing, or some value is neither bound (not a win/loss outcome).
    """
    x = _values(values)
    lo, hi = bounds
    if lo is None or hi is None or not hi > lo:
        raise ValueError(f"a rate needs finite bounds low < high, got {bounds}")
    wins = x == hi
    if not np.all(wins | (x == lo)):
        raise ValueError(f"a rate's values must each be {lo:g} or {hi:g}")
    n, k = int(x.size), int(wins.sum())
    scale = float(hi) - float(lo)
    mean = float(lo) + scale * k / n
    if n < 2:  # as for t and bootstrap: one episode is shown as its outcome, no interval
        return Summary(mean, math.nan, math.nan, math.nan, n, "wilson")
    p, z = k / n, _normal_quantile(0.5 + confidence / 2.0)
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    spread = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    low = 0.0 if k == 0 else max(centre - spread, 0.0)
    high = 1.0 if k == n else min(centre + spread, 1.0)
    low_v, high_v = float(lo) + scale * low, float(lo) + scale * high
    return Summary(mean, (high_v - low_v) / 2.0, low_v, high_v, n, "wilson")


def summarize(
    values: Sequence[float],
    method: str = "t",
    seed: int = 0,
    bounds: Bounds = _UNBOUNDED,
    rate: bool = False,
) -> Summary:
    """Dispatch to :func:`t_ci` (``"t"``) or :func:`bootstrap_ci` (``"bootstrap"``).

    With ``rate`` (a win rate: every value one of ``bounds``) the interval is
    :func:`wilson_ci` whatever ``method`` says, since both others collapse to zero width at
    all wins or all losses; values that are not win/loss outcomes fall back to ``method``.
    """
    if method not in ("t", "bootstrap"):
        raise ValueError(f"unknown CI method {method!r}; accepted: t, bootstrap")
    if rate:
        try:
            return wilson_ci(values, bounds=bounds)
        except ValueError:
            if len(values) == 0:
                raise
    if method == "t":
        return t_ci(values, bounds=bounds)
    if method == "bootstrap":
        return bootstrap_ci(values, seed=seed, bounds=bounds)
    raise ValueError(f"unknown CI method {method!r}; accepted: t, bootstrap")
