"""Result tables in the paper's layouts, rendered as Markdown, CSV and LaTeX.

A :class:`Table` is data (rows of cells under grouped columns); the three renderers only
format it, so the layouts are defined once (in :mod:`cosplay_agents.harness.report`) and the
formats cannot drift apart. Cells print as the paper does, ``mean +- half-width`` of the 95%
interval; the best mean of a column is bold when there are several rows.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field

from cosplay_agents.harness.stats import Summary

__all__ = ["Cell", "Column", "Table", "format_cell", "to_csv", "to_latex", "to_markdown"]

#: A cell is an interval summary, a bare number (e.g. the paper's "Avg." column) or empty.
Cell = Summary | float | None


@dataclass(frozen=True)
class Column:
    """One result column: ``title`` over ``metric`` (the paper's two-line headers)."""

    key: str
    title: str
    metric: str
    group: str = ""
    decimals: int = 1


@dataclass
class Table:
    """A titled grid: one row per agent, one cell per column.

    ``row_header`` titles the label column (``"Model"``, or ``"Game"`` for the skill table).
    ``supergroups`` (LaTeX only) adds a header row above the column groups, as the paper's
    Avalon table puts "Avalon" over "Good" and "Evil": ``(title, number of columns)`` pairs
    that must cover every column. ``note`` is a line under the caption (Markdown) or a
    comment under the table (LaTeX): what the numbers were measured against, e.g. the
    opponents of a multi-player table, which the caption of a fixed layout cannot say.
    """

    name: str
    caption: str
    columns: list[Column]
    rows: list[tuple[str, dict[str, Cell]]] = field(default_factory=list)
    highlight: bool = True
    row_header: str = "Model"
    supergroups: tuple[tuple[str, int], ...] = ()
    note: str = ""

    def best(self, key: str) -> float | None:
        """Largest mean in column ``key``, or ``None`` when fewer than two rows compete.

        Every metric in these tables is higher-is-better.
        """
        means = [_mean(cells.get(key)) for _, cells in self.rows]
        means = [m for m in means if m is not None]
        return max(means) if self.highlight and len(means) > 1 else None


def _mean(cell: Cell) -> float | None:
    if cell is None:
        return None
    return cell.mean if isinstance(cell, Summary) else float(cell)


def format_cell(cell: Cell, decimals: int, pm: str = " ± ") -> str:
    """``"176.0 ± 12.3"``; a single episode (no interval) prints its mean alone; empty is ``-``."""
    if cell is None:
        return "-"
    if isinstance(cell, Summary):
        if math.isnan(cell.half_width):
            return f"{cell.mean:.{decimals}f}"
        return f"{cell.mean:.{decimals}f}{pm}{cell.half_width:.{decimals}f}"
    return f"{float(cell):.{decimals}f}"


def _is_best(table: Table, column: Column, cell: Cell) -> bool:
    best, mean = table.best(column.key), _mean(cell)
    return best is not None and mean is not None and round(mean, 9) == round(best, 9)


def to_markdown(table: Table) -> str:
    """GitHub-flavoured Markdown: caption line, header, one row per agent."""
    header = [table.row_header] + [f"{c.title} {c.metric}".strip() for c in table.columns]
    lines = [f"**{table.caption}**", ""]
    if table.note:
        lines += [table.note, ""]
    lines.append("| " + " | ".join(header) + " |")
    lines.append("|" + "|".join([":---"] + [":---:"] * len(table.columns)) + "|")
    for label, cells in table.rows:
        out = [label]
        for column in table.columns:
            text = format_cell(cells.get(column.key), column.decimals)
            out.append(f"**{text}**" if _is_best(table, column, cells.get(column.key)) else text)
        lines.append("| " + " | ".join(out) + " |")
    return "\n".join(lines) + "\n"


def to_csv(table: Table) -> str:
    """Machine-readable CSV: per column a mean, a 95% half-width and an episode count."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    header = [table.row_header.lower()]
    for c in table.columns:
        name = f"{c.title} {c.metric}".strip()
        header += [f"{name} mean", f"{name} ci95", f"{name} n"]
    writer.writerow(header)
    for label, cells in table.rows:
        row: list[str] = [label]
        for c in table.columns:
            cell = cells.get(c.key)
            if cell is None:
                row += ["", "", ""]
            elif isinstance(cell, Summary):
                half = "" if math.isnan(cell.half_width) else f"{cell.half_width:.6g}"
                row += [f"{cell.mean:.6g}", half, str(cell.n)]
            else:
                row += [f"{float(cell):.6g}", "", ""]
        writer.writerow(row)
    return buffer.getvalue()


_LATEX_ESCAPES = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\^{}",
}


def _latex_escape(text: str) -> str:
    return "".join(_LATEX_ESCAPES.get(ch, ch) for ch in text)


def _groups(columns: list[Column]) -> list[tuple[str, int]]:
    groups: list[tuple[str, int]] = []
    for column in columns:
        if groups and groups[-1][0] == column.group:
            groups[-1] = (column.group, groups[-1][1] + 1)
        else:
            groups.append((column.group, 1))
    return groups


def _header_rows(groups: list[tuple[str, int]]) -> list[str]:
    r"""One grouped header row (``\multicolumn`` per group) and its ``\cmidrule`` line."""
    heads, rules, start = [""], [], 2
    for i, (name, n) in enumerate(groups):
        bar = "|" if i < len(groups) - 1 else ""
        heads.append(f"\\multicolumn{{{n}}}{{c{bar}}}{{\\textbf{{{_latex_escape(name)}}}}}")
        rules.append(f"\\cmidrule(lr){{{start}-{start + n - 1}}}")
        start += n
    return [" & ".join(heads) + " \\\\", "".join(rules)]


def to_latex(table: Table) -> str:
    r"""A booktabs ``tabular`` like the paper's: grouped headers, ``$m \pm h$`` cells, bold best.

    Needs ``booktabs``, ``makecell`` and ``bm`` in the preamble, as the paper does.
    """
    groups = _groups(table.columns)
    spec = "l" + "|".join("c" * n for _, n in groups)
    lines = [f"\\begin{{tabular}}{{{spec}}}", "\\toprule"]
    if table.supergroups:
        if sum(n for _, n in table.supergroups) != len(table.columns):
            raise ValueError(f"table {table.name}: supergroups must span every column")
        lines += _header_rows(list(table.supergroups))
    if any(name for name, _ in groups):
        lines += _header_rows(groups)
    arrow = " $\\uparrow$" if table.highlight else ""  # only where higher is better
    titles = [f"\\textbf{{{_latex_escape(table.row_header)}}}"] + [
        f"\\makecell{{\\textbf{{{_latex_escape(c.title)}}}\\\\ "
        f"\\textbf{{{_latex_escape(c.metric)}}}{arrow}}}"
        for c in table.columns
    ]
    lines += [" & ".join(titles) + " \\\\", "\\midrule"]
    for label, cells in table.rows:
        out = [_latex_escape(label)]
        for column in table.columns:
            cell = cells.get(column.key)
            text = format_cell(cell, column.decimals, pm=" \\pm ")
            if text == "-":
                out.append("--")
            elif _is_best(table, column, cell):
                out.append(f"$\\bm{{{text}}}$")
            else:
                out.append(f"${text}$")
        lines.append(" & ".join(out) + " \\\\")
    lines += ["\\bottomrule", "\\end{tabular}"]
    if table.note:  # a comment: the paper's own caption says it in prose
        lines.append(f"% {table.note}")
    return "\n".join(lines) + "\n"
