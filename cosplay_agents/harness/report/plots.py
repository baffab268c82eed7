"""Bar charts of a report's tables (matplotlib, Agg backend: no display needed).

``main.png``: one panel per game (the scales differ by orders of magnitude), one bar per
agent with its 95% interval. ``avalon.png`` / ``diplomacy.png``: per-role and per-power bars,
grouped by agent. Error bars run from the interval's clipped ends (``Summary.low`` /
``high``), so a win rate's bar never leaves [0, 100] %; each bar's label says its n.
"""

from __future__ import annotations

import math
from pathlib import Path

from cosplay_agents.harness.report.stats import Summary
from cosplay_agents.harness.report.tables import Table

__all__ = ["plot_tables"]

#: Axis labels with their units, for the metrics whose table names leave the unit out.
_UNITS = {"Win Rate": "Win rate (%)", "Mean SC": "Supply centres (of 34)", "SC": "Supply centres"}


def _bars(cells: list[object]) -> tuple[list[float], list[list[float]], list[int]]:
    """Means, asymmetric error extents ``[below, above]`` (from the clipped ends) and n."""
    means: list[float] = []
    below: list[float] = []
    above: list[float] = []
    counts: list[int] = []
    for cell in cells:
        if isinstance(cell, Summary) and not math.isnan(cell.half_width):
            means.append(cell.mean)
            below.append(max(cell.mean - cell.low, 0.0))
            above.append(max(cell.high - cell.mean, 0.0))
        else:
            means.append(cell.mean if isinstance(cell, Summary) else float("nan"))
            below.append(0.0)
            above.append(0.0)
        counts.append(cell.n if isinstance(cell, Summary) else 0)
    return means, [below, above], counts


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
        means, errors, counts = _bars([cells.get(column.key) for _, cells in table.rows])
        ax.bar(range(len(labels)), means, yerr=errors, capsize=4, color="tab:blue")
        ticks = [
            f"{label}\n(n={n})" if n else label for label, n in zip(labels, counts, strict=True)
        ]
        ax.set_xticks(range(len(labels)), ticks, rotation=30, ha="right")
        ax.set_title(column.title)
        ax.set_ylabel(_UNITS.get(column.metric, column.metric))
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
        means, errors, counts = _bars([cells.get(c.key) for c in table.columns])
        xs = [x + (i - (len(table.rows) - 1) / 2) * width for x in range(len(table.columns))]
        total = max(counts, default=0)  # the overall column counts every episode of the row
        ax.bar(xs, means, width=width, yerr=errors, capsize=3, label=f"{label} (n={total})")
    ax.set_xticks(range(len(table.columns)), [c.title for c in table.columns], rotation=20)
    ax.set_ylabel(_UNITS.get(table.columns[0].metric, table.columns[0].metric))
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
