"""Reusability statistics of a bank (the paper's Table 3) and its growth over updates.

Definitions (the paper gives names, not formulas; these are the natural readings, also what
the reference code's fields suggest):

* ``skills``: skills that are active now; ``categories``: distinct categories among them;
* ``mean_clauses``: mean contract size (added + deleted literals) over active skills;
* ``sub_episodes``: instances (segments) over active skills;
* ``max_instances`` / ``mean_instances``: of the instance counts per active skill;
* ``gini``: Gini coefficient of those counts (0 = every skill reused equally, towards 1 = one
  skill takes all the reuse);
* ``mean_versions``: mean skill version (1 + number of contract refinements);
* ``mean_episodes``: mean number of distinct episodes a skill's instances come from, the
  direct reading of "reused across episodes".
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from cosplay_agents.skills.bank import SkillBank

__all__ = ["gini", "growth_table", "plot_growth", "reusability", "reusability_table"]


def gini(counts: Sequence[float]) -> float:
    """Gini coefficient of non-negative ``counts`` (0 for an empty or all-zero list).

    Uses the sorted-rank form ``G = sum_i (2i - n - 1) x_i / (n * sum x)`` with ``i`` from 1.
    """
    xs = sorted(float(c) for c in counts)
    n, total = len(xs), sum(xs)
    if n == 0 or total <= 0:
        return 0.0
    weighted = sum((2 * (i + 1) - n - 1) * x for i, x in enumerate(xs))
    return weighted / (n * total)


def reusability(bank: SkillBank) -> dict[str, Any]:
    """The reusability row of ``bank`` (see the module docstring for each field)."""
    active = bank.active_skills()
    counts = [len(s.instances) for s in active]
    n = len(active)

    def mean(values: Sequence[float]) -> float:
        return round(sum(values) / len(values), 3) if values else 0.0

    return {
        "game": bank.game,
        "skills": n,
        "categories": len({s.category for s in active}),
        "mean_clauses": mean([s.contract.clauses for s in active]),
        "sub_episodes": sum(counts),
        "max_instances": max(counts, default=0),
        "mean_instances": mean(counts),
        "gini": round(gini(counts), 3),
        "mean_versions": mean([s.version for s in active]),
        "mean_episodes": mean([len(s.episodes()) for s in active]),
    }


_HEADERS = {
    "game": "Game",
    "skills": "#Skills",
    "categories": "#Cats",
    "mean_clauses": "Avg. Clauses",
    "sub_episodes": "Tot. Sub-Ep",
    "max_instances": "Max Inst",
    "mean_instances": "Avg. Inst",
    "gini": "Gini",
    "mean_versions": "Avg. Ver",
    "mean_episodes": "Avg. Episodes",
}


def _markdown(rows: Sequence[dict[str, Any]], headers: dict[str, str]) -> str:
    keys = list(headers)
    lines = [
        "| " + " | ".join(headers[k] for k in keys) + " |",
        "|" + "|".join("---" for _ in keys) + "|",
    ]
    lines += ["| " + " | ".join(str(row[k]) for k in keys) + " |" for row in rows]
    return "\n".join(lines)


def reusability_table(banks: Sequence[SkillBank]) -> str:
    """Markdown table with one reusability row per bank, in the paper's column order."""
    return _markdown([reusability(b) for b in banks], _HEADERS)


def growth_table(bank: SkillBank) -> str:
    """Markdown table of the bank's size after each update."""
    headers = {
        k: k.capitalize() for k in ("update", "discovered", "active", "merged", "split", "retired")
    }
    return _markdown([asdict(g) for g in bank.growth], headers)


def plot_growth(bank: SkillBank, path: str | os.PathLike[str]) -> Path:
    """Write the growth curves (discovered, active, merged, split, retired) to an image."""
    # slow to import; only plotting pays for it
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure  # slow to import; only plotting pays for it

    # A bare Figure on the Agg canvas: no pyplot state, no GUI backend, safe in any process.
    fig = Figure(figsize=(6, 3.5))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    xs = [g.update for g in bank.growth]
    for key in ("discovered", "active", "merged", "split", "retired"):
        ax.plot(xs, [getattr(g, key) for g in bank.growth], marker="o", label=key)
    ax.set_xlabel("bank update")
    ax.set_ylabel("skills")
    ax.set_title(f"Skill bank growth{f' ({bank.game})' if bank.game else ''}")
    ax.legend(fontsize="small")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(target)
    return target
