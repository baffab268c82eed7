"""Result tables in the paper's layouts, rendered as Markdown, CSV and LaTeX.

A :class:`Table` is data (rows of cells under grouped columns); the three renderers only
format it, so the layouts are defined once (in :mod:`cosplay_agents.harness.report.build`) and the
formats cannot drift apart. Cells print as the paper does, ``mean +- half-width`` of the 95%
interval, followed by the episode count ``(n=16)`` in Markdown and LaTeX (the CSV has an ``n``
column), because an interval means little without its n. An interval clipped to the metric's
range, or one not symmetric about the mean (a Wilson interval of a win rate, the stratified
bootstrap of an aggregate IQM), prints as ``mean [low, high]``, and one from fewer than
:data:`~cosplay_agents.harness.report.stats.FEW_EPISODES` episodes is flagged with a dagger and a
footnote. The best mean of a column is bold when it beats some row: a value every row ties on
(all zeros, say) is nobody's best.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field

from cosplay_agents.harness.report.stats import FEW_EPISODES, Summary

__all__ = [
    "FEW_NOTE",
    "Cell",
    "Column",
    "Table",
    "format_cell",
    "n_label",
    "to_csv",
    "to_latex",
    "to_markdown",
]

#: The footnote under a table with a flagged cell.
FEW_NOTE = (
    f"† fewer than {FEW_EPISODES} episodes: the interval is shown but says little "
    "(with n = 2 the t quantile is 12.7)."
)

#: A cell is an interval summary, a bare number (e.g. the paper's "Avg." column) or empty.
Cell = Summary | float | None
#: Interval methods not symmetric about the mean, so a cell prints their ends: Wilson (win
#: rates) and the stratified bootstrap of the aggregate IQM (:mod:`.aggregate`).
_ENDS = ("wilson", "stratified")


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
    ``show_n`` prints each interval's episode count in Markdown and LaTeX (off where the table
    has a count column of its own).
    """

    name: str
    caption: str
    columns: list[Column]
    rows: list[tuple[str, dict[str, Cell]]] = field(default_factory=list)
    highlight: bool = True
    row_header: str = "Model"
    supergroups: tuple[tuple[str, int], ...] = ()
    note: str = ""
    show_n: bool = True

    def best(self, key: str) -> float | None:
        """Largest mean in column ``key``, or ``None`` when no row is beaten.

        ``None`` when fewer than two rows compete or every row ties (all zeros is nobody's
        best); tied bests are all bold when some other row is lower. Every metric in these
        tables is higher-is-better.
        """
        means = [round(m, 9) for _, cells in self.rows if (m := _mean(cells.get(key))) is not None]
        if not self.highlight or len(means) < 2 or min(means) == max(means):
            return None
        return max(means)

    def flagged(self) -> bool:
        """Whether some interval cell rests on too few episodes (the table gets a footnote)."""
        return self.show_n and any(
            isinstance(cell, Summary) and _flag(cell)
            for _, cells in self.rows
            for cell in cells.values()
        )


def _mean(cell: Cell) -> float | None:
    if cell is None:
        return None
    return cell.mean if isinstance(cell, Summary) else float(cell)


def format_cell(cell: Cell, decimals: int, pm: str = " ± ") -> str:
    """``"176.0 ± 12.3"``, ``"50.0 [0.0, 100.0]"`` when clipped or Wilson; ``-`` when empty.

    A single episode (no interval) prints its mean alone.
    """
    if cell is None:
        return "-"
    if not isinstance(cell, Summary):
        return f"{float(cell):.{decimals}f}"
    text = f"{cell.mean:.{decimals}f}"
    if cell.clipped or (cell.method in _ENDS and not math.isnan(cell.half_width)):
        return f"{text} [{cell.low:.{decimals}f}, {cell.high:.{decimals}f}]"
    if math.isnan(cell.half_width):
        return text
    return f"{text}{pm}{cell.half_width:.{decimals}f}"


def _flag(cell: Summary) -> bool:
    return 1 < cell.n and cell.few


def n_label(cell: Cell) -> str:
    """``"n=16"``, with a dagger when the interval rests on too few episodes; ``""`` if no n."""
    if not isinstance(cell, Summary):
        return ""
    return f"n={cell.n}{'†' if _flag(cell) else ''}"


def _is_best(table: Table, column: Column, cell: Cell) -> bool:
    best, mean = table.best(column.key), _mean(cell)
    return best is not None and mean is not None and round(mean, 9) == best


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
            cell = cells.get(column.key)
            text = format_cell(cell, column.decimals)
            text = f"**{text}**" if _is_best(table, column, cell) else text
            counted = n_label(cell) if table.show_n else ""
            out.append(f"{text} ({counted})" if counted else text)
        lines.append("| " + " | ".join(out) + " |")
    if table.flagged():
        lines += ["", FEW_NOTE]
    return "\n".join(lines) + "\n"


def to_csv(table: Table) -> str:
    """Machine-readable CSV: per column mean, 95% half-width, n, and the interval's ends.

    ``low`` / ``high`` are the ends after clipping to the metric's range, so a reader of the
    CSV gets the same interval a Markdown reader sees.
    """
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    header = [table.row_header.lower()]
    for c in table.columns:
        name = f"{c.title} {c.metric}".strip()
        header += [f"{name} {part}" for part in ("mean", "ci95", "n", "low", "high")]
    writer.writerow(header)
    for label, cells in table.rows:
        row: list[str] = [label]
        for c in table.columns:
            cell = cells.get(c.key)
            if cell is None:
                row += [""] * 5
            elif isinstance(cell, Summary):
                ends = [] if math.isnan(cell.half_width) else [cell.half_width, cell.low, cell.high]
                half, low, high = (f"{v:.6g}" for v in ends) if ends else ("", "", "")
                row += [f"{cell.mean:.6g}", half, str(cell.n), low, high]
            else:
                row += [f"{float(cell):.6g}", "", "", "", ""]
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
                continue
            text = f"$\\bm{{{text}}}$" if _is_best(table, column, cell) else f"${text}$"
            if table.show_n and isinstance(cell, Summary):
                dagger = "$^\\dagger$" if _flag(cell) else ""
                text += f" {{\\scriptsize ($n{{=}}{cell.n}$){dagger}}}"
            out.append(text)
        lines.append(" & ".join(out) + " \\\\")
    lines += ["\\bottomrule", "\\end{tabular}"]
    if table.note:  # a comment: the paper's own caption says it in prose
        lines.append(f"% {table.note}")
    if table.flagged():
        lines.append(f"% {FEW_NOTE.replace('†', 'dagger:')}")
    return "\n".join(lines) + "\n"
