"""The report's tables, built from the values a run's records gave per agent and key.

Kept apart from :mod:`cosplay_agents.harness.report.build` (which reads the records, decides what
counts and writes the files) because these are the layouts: the columns, captions and cells
of Table 1, the keyed per-role and per-power tables, the summary and the fallbacks table.
``cell`` is the report's function from a list of values to a summarised cell, so every
table clips and counts its intervals the same way.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping
from typing import Any

import numpy as np

from cosplay_agents.harness.games import GAMES
from cosplay_agents.harness.report.tables import Column, Table

__all__ = ["Values", "fallback_table", "keyed_table", "main_table", "summary_table"]

_SINGLE = ("2048", "tetris", "candy", "mario")
#: The row whose per-game means "Norm." divides by.
_BASELINE = "scripted"
_MAIN_CAPTION = (
    "Performance across game categories (mean ± 95% CI, n episodes). Avg. is the paper's raw "
    "mean of the single-player rewards; Norm. is the mean over those games of the reward as % "
    f"of the {_BASELINE} baseline's in this run."
)


class Values:
    """Values per (agent, key), in agent first-seen order (what every table is built from)."""

    def __init__(self) -> None:
        self.data: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))

    def add(self, agent: str, key: str, value: float) -> None:
        """Note one value of ``agent`` under ``key``."""
        self.data[agent][key].append(value)


def fallback_table(counts: Mapping[str, list[int]]) -> Table:
    """Per LLM row and game: decisions, fallbacks and their rate, pooled over episodes."""
    columns = [
        Column("decisions", "Decisions", "", decimals=0),
        Column("fallbacks", "Fallbacks", "", decimals=0),
        Column("rate", "Fallback", "Rate (%)"),
    ]
    caption = (
        "Decisions whose reply was replaced by the rule-based fallback (the agent's own seats, "
        "pooled over episodes): a high rate means the fallback, not the model, played."
    )
    table = Table("fallbacks", caption, columns, highlight=False, show_n=False)
    for label, (fell_back, decisions) in counts.items():
        rate = 100.0 * fell_back / decisions if decisions else None
        cells = {"decisions": float(decisions), "fallbacks": float(fell_back), "rate": rate}
        table.rows.append((label, cells))
    return table


def main_table(values: Values, cell: Any) -> Table:
    """Table 1: the single-player rewards, their Avg. and Norm., Avalon and Diplomacy."""
    columns = [
        Column(g, GAMES[g].title, "Reward", "Single-Player") for g in ("2048", "tetris", "candy")
    ]
    columns += [
        Column("mario", "Super Mario Bros", "Reward", "Single-Player"),
        Column("avg", "Avg.", "Reward", "Single-Player"),
        Column("norm", "Norm.", f"% {_BASELINE.capitalize()}", "Single-Player"),
        Column("avalon", "Avalon", "Win Rate", "Multi-Player"),
        Column("diplomacy", "Diplomacy", "Mean SC", "Multi-Player", decimals=2),
    ]
    table = Table("main", _MAIN_CAPTION, columns)
    # "Avg." and "Norm." are over the single-player games of the run; a row that skipped one
    # of them (an LLM agent on a reduced budget) shows "-" rather than an average over fewer.
    played = [g for g in _SINGLE if any(per_game.get(g) for per_game in values.data.values())]
    rows = {
        agent: {
            key: cell(per_game.get(key), GAMES[key].bounds, GAMES[key].metric == "Win Rate")
            for key in GAMES
        }
        for agent, per_game in values.data.items()
    }
    baseline = rows.get(_BASELINE, {})
    for agent, cells in rows.items():
        singles = [cells[g].mean for g in played if cells.get(g) is not None]
        complete = bool(singles) and len(singles) == len(played)
        cells["avg"] = float(np.mean(singles)) if complete else None
        cells["norm"] = _normalised(cells, baseline, played) if complete else None
        table.rows.append((agent, cells))
    return table


def _normalised(
    cells: Mapping[str, Any], baseline: Mapping[str, Any], games: list[str]
) -> float | None:
    """Mean over ``games`` of ``100 * mean / baseline mean``; None without a positive baseline.

    A ratio to a baseline of 0 or below (Mario's reward can be negative) has no meaning, so
    such a game leaves the cell empty rather than averaged over fewer games.
    """
    ratios = []
    for game in games:
        base = baseline.get(game)
        if base is None or base.mean <= 0:
            return None
        ratios.append(100.0 * cells[game].mean / base.mean)
    return float(np.mean(ratios)) if ratios else None


def keyed_table(
    name: str,
    caption: str,
    spec: list[tuple[str, str, str, str]],
    values: Values,
    cell: Any,
    order: list[str] | None = None,
    decimals: int = 1,
    supergroups: tuple[tuple[str, int], ...] = (),
    note: str = "",
) -> Table:
    """One column per key of ``spec``, in ``order`` when given (per role, per power)."""
    by_key = {
        key: Column(key, title, metric, group, decimals) for key, title, metric, group in spec
    }
    keys = order or [key for key, *_ in spec]
    columns = [by_key[k] for k in keys]
    table = Table(name, caption, columns, supergroups=supergroups, note=note)
    for agent, per_key in values.data.items():
        table.rows.append((agent, {k: cell(per_key.get(k)) for k in keys}))
    return table


def summary_table(values: Values, cell: Any) -> Table:
    """The checking table: episodes, failures, return, native score and length per game."""
    columns = [
        Column("episodes", "Episodes", "", decimals=0),
        Column("failed", "Failed", "", decimals=0),
        Column("return", "Return", ""),
        Column("score", "Score", ""),
        Column("length", "Length", ""),
    ]
    table = Table(
        "summary",
        "Episodes per agent and game (mean ± 95% CI).",
        columns,
        highlight=False,
        show_n=False,  # the Episodes column is the n
    )
    for agent, per_key in values.data.items():
        for game in GAMES:
            returns = per_key.get(f"{game}:return", [])
            n_failed = len(per_key.get(f"{game}:failed", []))
            if not returns and not n_failed:
                continue
            cells = {
                "episodes": float(len(returns)),
                "failed": float(n_failed),
                "return": cell(returns),
                "score": cell(per_key.get(f"{game}:score")),
                "length": cell(per_key.get(f"{game}:length"), (0.0, None)),
            }
            table.rows.append((f"{agent} / {game}", cells))
    return table
