"""The skill-bank part of a harness report: the paper's reusability table and bank growth.

A run folder may hold skill banks under ``RUN_DIR/skills/*.json`` (``cosplay skills
RUN_DIR/skills/2048.json --update RUN_DIR --game 2048`` writes one); ``cosplay report`` adds, for
all of them, one reusability table (Table 3 of the paper, one row per bank) and, per bank, a growth
table (discovered / active / merged / split / retired after each update) and a growth plot. The
tables are :class:`~cosplay_agents.harness.report.tables.Table` objects, so they come out in
Markdown, CSV and LaTeX like the result tables. A bank that does not load is reported, not fatal:
the rest of the report is still worth having.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

from cosplay_agents.harness.report.tables import Column, Table
from cosplay_agents.skills.bank import BankFormatError, SkillBank
from cosplay_agents.skills.stats import plot_growth, reusability

__all__ = ["SKILLS_DIR", "find_banks", "skill_tables"]

#: Folder of a run that ``cosplay report`` searches for skill banks.
SKILLS_DIR = "skills"

#: (field of ``reusability()``, title, metric, decimals), in the paper's Table 3 order.
_REUSE_COLUMNS: tuple[tuple[str, str, str, int], ...] = (
    ("skills", "#Skills", "", 0),
    ("categories", "#Cats", "", 0),
    ("mean_clauses", "Avg.", "Clauses", 2),
    ("sub_episodes", "Tot.", "Sub-Ep", 0),
    ("max_instances", "Max", "Inst", 0),
    ("mean_instances", "Avg.", "Inst", 1),
    ("gini", "Gini", "", 3),
    ("mean_versions", "Avg.", "Ver", 1),
    ("mean_episodes", "Avg.", "Episodes", 1),
)

_GROWTH_KEYS = ("discovered", "active", "merged", "split", "retired")


def find_banks(run_dir: str | os.PathLike[str]) -> list[Path]:
    """Skill-bank files of a run, sorted (temporary files of interrupted saves excluded)."""
    folder = Path(run_dir) / SKILLS_DIR
    if not folder.is_dir():
        return []
    return sorted(p for p in folder.glob("*.json") if not p.name.startswith("."))


def skill_tables(
    banks: Iterable[str | os.PathLike[str]], plot_dir: Path | None = None
) -> tuple[dict[str, Table], list[Path], dict[str, str]]:
    """Build the reusability and growth tables of ``banks``.

    Returns ``(tables, plots, errors)``: tables by name (``skills`` and ``skills_growth_<stem>``),
    the growth plots written to ``plot_dir`` (none if it is ``None``), and bank path -> error
    for the banks that could not be loaded.
    """
    reuse = Table(
        "skills",
        "Skill reusability statistics of the skill banks (the paper's Table 3).",
        [Column(k, t, m, decimals=d) for k, t, m, d in _REUSE_COLUMNS],
        highlight=False,
        row_header="Game",
    )
    tables: dict[str, Table] = {"skills": reuse}
    plots: list[Path] = []
    errors: dict[str, str] = {}
    for path in banks:
        path = Path(path)
        try:
            bank = SkillBank.load(path)
        except (BankFormatError, OSError) as exc:
            errors[str(path)] = str(exc)
            continue
        row = reusability(bank)
        label = bank.game or path.stem
        reuse.rows.append((label, {k: float(row[k]) for k, *_ in _REUSE_COLUMNS}))
        growth = Table(
            f"skills_growth_{path.stem}",
            f"Skill bank growth over updates ({label}).",
            [Column(k, k.capitalize(), "", decimals=0) for k in _GROWTH_KEYS],
            highlight=False,
            row_header="Update",
        )
        for point in bank.growth:
            growth.rows.append(
                (str(point.update), {k: float(getattr(point, k)) for k in _GROWTH_KEYS})
            )
        tables[growth.name] = growth
        if plot_dir is not None and bank.growth:
            plots.append(plot_growth(bank, plot_dir / f"{growth.name}.png"))
    return tables, plots, errors
