"""The run's result tables for the site, each cell knowing the episodes behind it.

The numbers are the report's own: :func:`cosplay_agents.harness.report.build.build_tables` builds
the tables and :func:`~cosplay_agents.harness.report.tables.format_cell` prints the cells, so the
site and ``report/*.md`` cannot disagree. What this module adds is the inverse map, cell ->
episodes, following the same rules as the report (only ``ok`` records of the agent under test;
Avalon by role, side and overall; Diplomacy by power), so a click on a cell lists exactly the
episodes its mean was taken over.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping, Sequence
from typing import Any

from cosplay_agents.harness.report.build import build_tables
from cosplay_agents.harness.report.stats import Summary
from cosplay_agents.harness.report.tables import Table, format_cell

__all__ = ["cell_episodes", "site_tables"]

_SINGLE = ("2048", "tetris", "candy", "mario")

CellKey = tuple[str, str, str]


def cell_episodes(records: Sequence[Mapping[str, Any]]) -> dict[CellKey, list[str]]:
    """``(table, row label, column key) -> episode ids``, by the report's grouping rules."""
    cells: dict[CellKey, list[str]] = defaultdict(list)
    for record in records:
        agent, game, episode = str(record["agent"]), str(record["game"]), str(record["episode_id"])
        row = f"{agent} / {game}"
        if record.get("status") != "ok":
            cells[("summary", row, "failed")].append(episode)
            continue
        cells[("main", agent, game)].append(episode)
        if game in _SINGLE:
            cells[("main", agent, "avg")].append(episode)
        for column in ("episodes", "return", "length"):
            cells[("summary", row, column)].append(episode)
        if record.get("score") is not None:
            cells[("summary", row, "score")].append(episode)
        outcome = record.get("outcome") or {}
        if game == "avalon":
            for key in (str(outcome.get("role", "")), str(outcome.get("side", "")), "overall"):
                cells[("avalon", agent, key)].append(episode)
        elif game == "diplomacy":
            cells[("diplomacy", agent, str(record["seat"]))].append(episode)
            cells[("diplomacy", agent, "mean")].append(episode)
    return cells


def _cell(value: Any, decimals: int) -> dict[str, Any]:
    out: dict[str, Any] = {"text": format_cell(value, decimals)}
    if isinstance(value, Summary):
        out.update(mean=value.mean, n=value.n)
        if value.half_width == value.half_width:  # not NaN: JSON has no NaN
            out.update(half_width=value.half_width, low=value.low, high=value.high)
    elif value is not None:
        out["mean"] = float(value)
    return out


def _table(table: Table, cells: Mapping[CellKey, list[str]], keys: Mapping[str, str]) -> dict:
    rows = []
    for label, values in table.rows:
        out = {}
        for column in table.columns:
            value = values.get(column.key)
            cell = _cell(value, column.decimals)
            best = table.best(column.key)
            mean = cell.get("mean")
            cell["best"] = (
                best is not None and mean is not None and round(mean, 9) == round(best, 9)
            )
            ids = cells.get((table.name, label, column.key), [])
            cell["episodes"] = [keys[i] for i in ids if i in keys]
            out[column.key] = cell
        rows.append({"label": label, "cells": out})
    return {
        "name": table.name,
        "caption": table.caption,
        "note": table.note,
        "row_header": table.row_header,
        "columns": [
            {"key": c.key, "title": c.title, "metric": c.metric, "group": c.group}
            for c in table.columns
        ],
        "rows": rows,
    }


def site_tables(
    records: Sequence[Mapping[str, Any]], keys: Mapping[str, str], method: str = "t"
) -> list[dict[str, Any]]:
    """The non-empty result tables of ``records`` as the site shows them.

    ``keys`` maps an episode id to its site key (episodes the site holds); a cell lists the
    site keys of its episodes.
    """
    tables, _failed = build_tables(records, method)
    cells = cell_episodes(records)
    return [_table(t, cells, keys) for t in tables.values() if t.rows]
