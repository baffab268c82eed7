"""Bar charts of a report's tables (matplotlib, Agg backend: no display needed).

``main.png``: one panel per game (the scales differ by orders of magnitude), one bar per
agent with its 95% interval. ``avalon.png`` / ``diplomacy.png``: per-role and per-power bars,
grouped by agent.
"""

from __future__ import annotations

import math
from pathlib import Path

from cosplay_agents.harness.stats import Summary
from cosplay_agents.harness.tables import Table

__all__ = ["plot_tables"]


def _bars(cells: list[object]) -> tuple[list[float], list[float]]:
    means, errors = [], []
    for cell in cells:
        if isinstance(cell, Summary):
            means.append(cell.mean)
            errors.append(0.0 if math.isnan(cell.half_width) else cell.half_width)
        else:
            means.append(float("nan"))
            errors.append(0.0)
    return means, errors


def _plot_panels(table: Table, path: Path) -> Path:
    import matplotlib  # slow to import; only plotting pays for it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # slow to import; only plotting pays for it

    columns = [
        c for c in table.columns if any(isinstance(r[1].get(c.key), Summary) for r in table.rows)
    ]
    fig, axes = plt.subplots(1, len(columns), figsize=(3.2 * len(columns), 3.2), squeeze=False)
    labels = [label for label, _ in table.rows]
    for ax, column in zip(axes[0], columns, strict=True):
        means, errors = _bars([cells.get(column.key) for _, cells in table.rows])
        ax.bar(range(len(labels)), means, yerr=errors, capsize=4, color="tab:blue")
        ax.set_xticks(range(len(labels)), labels, rotation=30, ha="right")
        ax.set_title(f"{column.title}\n{column.metric}")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _plot_grouped(table: Table, path: Path) -> Path:
    import matplotlib  # slow to import; only plotting pays for it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # slow to import; only plotting pays for it

    fig, ax = plt.subplots(figsize=(1.2 * len(table.columns) + 3, 3.6))
    width = 0.8 / max(len(table.rows), 1)
    for i, (label, cells) in enumerate(table.rows):
        means, errors = _bars([cells.get(c.key) for c in table.columns])
        xs = [x + (i - (len(table.rows) - 1) / 2) * width for x in range(len(table.columns))]
        ax.bar(xs, means, width=width, yerr=errors, capsize=3, label=label)
    ax.set_xticks(range(len(table.columns)), [c.title for c in table.columns], rotation=20)
    ax.set_ylabel(table.columns[0].metric)
    ax.set_title(table.caption)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_tables(tables: dict[str, Table], out_dir: Path) -> list[Path]:
    """Write one PNG per non-empty table among main / avalon / diplomacy."""
    written = []
    if tables.get("main") and tables["main"].rows:
        written.append(_plot_panels(tables["main"], out_dir / "main.png"))
    for name in ("avalon", "diplomacy"):
        if tables.get(name) and tables[name].rows:
            written.append(_plot_grouped(tables[name], out_dir / f"{name}.png"))
    return written
