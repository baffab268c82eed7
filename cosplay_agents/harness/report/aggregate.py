"""The aggregate view across games: IQM with stratified bootstrap CIs and performance profiles.

Agarwal et al. ("Deep RL at the edge of the statistical precipice", NeurIPS 2021; the
``rliable`` library) argue that a few runs per task call for aggregates that are robust and
come with their uncertainty: the interquartile mean (IQM: the mean of the middle 50% of all
normalised runs pooled over tasks) with a *stratified* bootstrap CI (runs resampled with
replacement within each task, independently), and performance profiles (the fraction of runs
whose normalised score exceeds each threshold tau). This module gives that view for the
single-player games, normalised as the report's "Norm." column is: each episode's reward as a
percentage of the ``scripted`` baseline's mean reward on the same game in the same run. The
baseline's mean is taken as fixed, as rliable takes its reference scores.

Which parts of rliable 1.2 are used, and why not all: :func:`rliable.metrics.aggregate_iqm`
gives the IQM and :func:`rliable.plot_utils.plot_performance_profiles` draws the profiles.
``rliable.library`` (its ``StratifiedBootstrap``) is not: it imports ``arch`` < 8 (rliable's
own pin), whose releases fail to import with pandas 3, and its ``update_indices`` draws from
numpy's *global* random state (``np.random.choice``) whatever ``random_state`` it is given, so
a reproducible result would need global seeding. The same stratified bootstrap is
:func:`scipy.stats.bootstrap` over one sample per game (``paired=False`` resamples each sample
on its own), driven by a :class:`numpy.random.Generator` seeded here: the same seed gives the
same interval. The statistic resampled is :func:`scipy.stats.trim_mean` at 25%, the function
``aggregate_iqm`` itself calls. Episodes are pooled over games; with the same number of
episodes per game, as every preset runs, that is rliable's score matrix exactly.

rliable is the optional ``stats`` extra (``pip install 'cosplay[stats]'``); asking for the
aggregate without it raises :class:`MissingStatsExtra`, which says so.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cosplay_agents.harness.games import GAMES
from cosplay_agents.harness.report.stats import Summary
from cosplay_agents.harness.report.tables import Column, Table

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "BASELINE",
    "GAMES_AGGREGATED",
    "RESAMPLES",
    "MissingStatsExtra",
    "NormalisedScores",
    "PerformanceProfile",
    "aggregate_table",
    "build_aggregate",
    "iqm",
    "iqm_ci",
    "normalised_scores",
    "performance_profile",
    "plot_profiles",
    "profile_figure",
    "require_rliable",
    "single_episode_free",
]

#: The row every episode's reward is divided by (as for the report's "Norm." column).
BASELINE = "scripted"
#: The games the aggregate can cover: the single-player ones, whose rewards "Norm." averages.
GAMES_AGGREGATED = ("2048", "tetris", "candy", "mario")
#: Bootstrap resamples of the IQM, as the report's ``--bootstrap`` cells (rliable's 50,000
#: moved the ends of a 64-episode example by 0.04 points, at five times the time), and of each
#: performance-profile point (rliable's default).
RESAMPLES = 10_000
PROFILE_RESAMPLES = 2_000
_INSTALL = "pip install 'cosplay[stats]'"
X_LABEL = "Normalised score τ (% of the scripted mean on its game)"
Y_LABEL = "Fraction of episodes with score > τ"


class MissingStatsExtra(ImportError):
    """The aggregate view was asked for without rliable (the ``stats`` extra) installed."""


def require_rliable() -> None:
    """Raise :class:`MissingStatsExtra`, with the install command, unless rliable imports."""
    try:
        import rliable.metrics  # noqa: F401  (only checks that the extra is there)
    except ImportError as exc:
        raise MissingStatsExtra(
            f"the aggregate view (IQM, performance profiles) needs rliable: {_INSTALL}"
        ) from exc


@dataclass
class NormalisedScores:
    """Per agent and game, each ok episode's reward as % of the baseline's mean there.

    ``games`` are those the aggregate covers; ``left_out`` says, per game or agent that is
    not covered, why (no baseline episodes, a baseline mean that is not positive, a game
    the agent did not play), so a reader knows what the aggregate is over.
    """

    games: list[str]
    scores: dict[str, list[np.ndarray]] = field(default_factory=dict)
    left_out: dict[str, str] = field(default_factory=dict)

    def pooled(self, agent: str) -> np.ndarray:
        """Every covered episode of ``agent``, pooled over the games."""
        return np.concatenate(self.scores[agent])


def normalised_scores(
    records: Iterable[Mapping[str, Any]], baseline: str = BASELINE
) -> NormalisedScores:
    """Collect the Table-1 reward of every ok record and divide it by the baseline's mean.

    A game enters when the baseline row has ok episodes there with a positive mean (a ratio
    to 0 or below means nothing; Mario's reward can be negative); an agent enters when it
    has an ok episode in every such game, since an aggregate over fewer games is not the
    same quantity. Agents keep their first-seen order.
    """
    values: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for record in records:
        game = str(record["game"])
        if record.get("status") != "ok" or game not in GAMES_AGGREGATED:
            continue
        values[str(record["agent"])][game].append(GAMES[game].metric_value(record))
    played = [g for g in GAMES_AGGREGATED if any(per_game.get(g) for per_game in values.values())]
    result = NormalisedScores(games=[])
    reference = values.get(baseline, {})
    means: dict[str, float] = {}
    for game in played:
        if not reference.get(game):
            result.left_out[game] = f"no {baseline} episodes to normalise by"
        elif (mean := float(np.mean(reference[game]))) <= 0:
            result.left_out[game] = f"the {baseline} mean is {mean:g}, not positive"
        else:
            result.games.append(game)
            means[game] = mean
    if not result.games:
        return result
    for agent, per_game in values.items():
        missing = [GAMES[g].title for g in result.games if not per_game.get(g)]
        if missing:
            result.left_out[agent] = f"no ok episodes of {', '.join(missing)}"
            continue
        result.scores[agent] = [
            100.0 * np.asarray(per_game[g], dtype=float) / means[g] for g in result.games
        ]
    return result


def iqm(samples: Sequence[np.ndarray]) -> float:
    """The IQM (rliable's) of every game's episodes pooled: the mean of the middle 50%."""
    from rliable import metrics  # the optional extra; require_rliable() says what is missing

    return float(metrics.aggregate_iqm(np.concatenate([np.asarray(s) for s in samples])))


def _pooled_iqm(*samples: np.ndarray, axis: int = -1) -> np.ndarray:
    """The IQM of each resample (vectorised over a leading batch axis), as aggregate_iqm."""
    from scipy import stats  # about a second to import; only the aggregate pays for it

    return stats.trim_mean(np.concatenate(samples, axis=axis), 0.25, axis=axis)


def _stratified(
    samples: Sequence[np.ndarray], statistic: Any, resamples: int, seed: int, confidence: float
) -> tuple[np.ndarray, np.ndarray]:
    """Percentile CI of ``statistic`` with episodes resampled within each game (seeded)."""
    from scipy import stats  # about a second to import; only the aggregate pays for it

    result = stats.bootstrap(
        [np.asarray(s, dtype=float) for s in samples],
        statistic,
        paired=False,  # each game's episodes are resampled on their own: the strata
        vectorized=True,
        n_resamples=resamples,
        batch=1_000,  # bounds memory: profiles hold batch x thresholds x episodes booleans
        confidence_level=confidence,
        method="percentile",
        rng=np.random.default_rng(seed),
    )
    ci = result.confidence_interval
    return np.asarray(ci.low, dtype=float), np.asarray(ci.high, dtype=float)


def single_episode_free(samples: Sequence[np.ndarray]) -> bool:
    """Whether every game has two episodes or more, as a stratified interval needs."""
    return all(np.asarray(s).size >= 2 for s in samples)


def iqm_ci(
    samples: Sequence[np.ndarray],
    confidence: float = 0.95,
    resamples: int = RESAMPLES,
    seed: int = 0,
) -> Summary:
    """The IQM with its stratified bootstrap CI (``method="stratified"``; ends printed).

    A game with a single episode gives no interval (``nan``; the cell shows the IQM alone):
    resampled within its game, that episode is the same in every resample, so the interval
    would claim its game has no spread at all (and one episode in all is the report's
    single-episode cell). Episodes that all score the same give a zero-width interval.
    """
    pooled = np.concatenate([np.asarray(s, dtype=float) for s in samples])
    if pooled.size == 0:
        raise ValueError("no episodes to aggregate")
    point, n = iqm(samples), int(pooled.size)
    if not single_episode_free(samples):
        return Summary(point, math.nan, math.nan, math.nan, n, "stratified")
    if float(np.ptp(pooled)) == 0.0:
        return Summary(point, 0.0, point, point, n, "stratified")
    low, high = (float(v) for v in _stratified(samples, _pooled_iqm, resamples, seed, confidence))
    return Summary(point, (high - low) / 2.0, low, high, n, "stratified")


@dataclass(frozen=True)
class PerformanceProfile:
    """Fraction of episodes scoring above each threshold, with its pointwise 95% CI."""

    taus: np.ndarray
    fraction: np.ndarray
    low: np.ndarray
    high: np.ndarray
    n: int


def performance_profile(
    samples: Sequence[np.ndarray],
    taus: np.ndarray,
    resamples: int = PROFILE_RESAMPLES,
    seed: int = 0,
    confidence: float = 0.95,
) -> PerformanceProfile:
    """The score-distribution profile (rliable's), ``mean(score > tau)``, with stratified CIs."""
    taus = np.asarray(taus, dtype=float)

    def above(*resampled: np.ndarray, axis: int = -1) -> np.ndarray:
        pooled = np.concatenate(resampled, axis=axis)
        fractions = (pooled[..., None, :] > taus[:, None]).mean(axis=-1)
        return np.moveaxis(fractions, -1, 0)  # scipy wants one output per leading index

    pooled = np.concatenate([np.asarray(s, dtype=float) for s in samples])
    fraction = above(pooled)
    if not single_episode_free(samples) or float(np.ptp(pooled)) == 0.0:  # no band, as iqm_ci
        return PerformanceProfile(taus, fraction, fraction, fraction, int(pooled.size))
    low, high = _stratified(samples, above, resamples, seed, confidence)
    return PerformanceProfile(taus, fraction, low, high, int(pooled.size))


def aggregate_table(scores: NormalisedScores, seed: int = 0, resamples: int = RESAMPLES) -> Table:
    """One row per agent: the IQM (% of scripted) with its stratified CI; n is episodes."""
    titles = ", ".join(GAMES[g].title for g in scores.games) or "no game"
    caption = (
        f"Aggregate over {titles}: interquartile mean (IQM) of each episode's reward as % of "
        f"the {BASELINE} baseline's mean on its game, 95% stratified bootstrap CI (episodes "
        f"resampled within each game; {resamples:,} resamples, seed {seed}); n = episodes."
    )
    left_out = "; ".join(f"{key}: {why}" for key, why in scores.left_out.items())
    alone = [a for a, samples in scores.scores.items() if not single_episode_free(samples)]
    notes = [f"Left out: {left_out}."] if left_out else []
    if alone:
        notes.append(
            f"No interval for {', '.join(alone)}: a game with one episode has no spread to "
            "resample."
        )
    table = Table(
        "aggregate",
        caption,
        [Column("iqm", "IQM", f"% {BASELINE.capitalize()}", "Single-Player")],
        note=" ".join(notes),
    )
    for agent, samples in scores.scores.items():
        table.rows.append((agent, {"iqm": iqm_ci(samples, resamples=resamples, seed=seed)}))
    return table


def _taus(scores: NormalisedScores, points: int = 101) -> np.ndarray:
    """Thresholds from 0 (or the lowest score) to the highest score over every agent."""
    pooled = np.concatenate([scores.pooled(a) for a in scores.scores])
    return np.linspace(min(0.0, float(pooled.min())), max(float(pooled.max()), 100.0), points)


def profile_figure(scores: NormalisedScores, seed: int = 0) -> Figure:
    """The performance profiles of every agent on one axis (rliable's plot), n per label."""
    import matplotlib  # slow to import; only plotting pays for it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # slow to import; only plotting pays for it
    from rliable import plot_utils  # the optional extra (imports seaborn)

    taus = _taus(scores)
    profiles = {
        f"{agent} (n={sum(len(s) for s in samples)}"
        f"{'' if single_episode_free(samples) else ', no CI'})": performance_profile(
            samples, taus, seed=seed
        )
        for agent, samples in scores.scores.items()
    }
    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    plot_utils.plot_performance_profiles(
        {label: p.fraction for label, p in profiles.items()},
        taus,
        performance_profile_cis={label: (p.low, p.high) for label, p in profiles.items()},
        ax=ax,
        xlabel=X_LABEL,
        ylabel=Y_LABEL,
        labelsize="medium",
        ticklabelsize="medium",
        legend=True,
        legendsize="small",
    )
    ax.axvline(100.0, color="grey", linestyle=":", linewidth=1.0, label=f"{BASELINE} mean")
    ax.legend(fontsize="small")
    titles = ", ".join(GAMES[g].title for g in scores.games)
    ax.set_title(
        f"Performance profiles over {titles}\n(shaded: 95% stratified bootstrap CI)",
        fontsize="medium",
    )
    fig.tight_layout()
    return fig


def plot_profiles(scores: NormalisedScores, path: Path, seed: int = 0) -> Path:
    """Write :func:`profile_figure` as a PNG at ``path``."""
    import matplotlib.pyplot as plt  # already imported by profile_figure

    fig = profile_figure(scores, seed=seed)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def build_aggregate(
    records: Iterable[Mapping[str, Any]], out_dir: Path | None, seed: int = 0
) -> tuple[Table, list[Path]]:
    """The aggregate table and, with ``out_dir``, ``aggregate_profile.png`` written there."""
    require_rliable()
    scores = normalised_scores(records)
    table = aggregate_table(scores, seed=seed)
    if out_dir is None or not scores.scores:
        return table, []
    return table, [plot_profiles(scores, out_dir / "aggregate_profile.png", seed=seed)]
