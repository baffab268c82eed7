"""Rebuild the paper's tables (and plots) from a run folder's records.

Layouts, from ``cos-play.tex``: Table 1 (per-game reward for the single-player games, their
average, Avalon win rate and Diplomacy mean supply centres), the Avalon per-role table (Merlin,
Servant, Good avg., Assassin, Minion, Evil avg., overall) and the Diplomacy per-power table.
A ``summary`` table (episodes, failures, return, native score, length) is added for checking,
a ``fallbacks`` table says per LLM row how often a reply was replaced by the rule-based
fallback (so a reader sees whether the model or the fallback played), with skill banks the
reusability table (the paper's Table 3) and each bank's growth (:mod:`.skills`), and
on request the IQM across games with performance profiles (:mod:`.aggregate`).
Intervals are clipped to each metric's possible range (:attr:`GameSpec.bounds`); win rates get
Wilson score intervals (:func:`~cosplay_agents.harness.report.stats.wilson_ci`). Table 1's
"Avg." is kept as the paper's raw mean of the four single-player rewards (comparable with the
paper, but dominated by the largest scale); "Norm." beside it averages each game's reward as a
percentage of the scripted baseline's in the same run, which no single game dominates.
Only ``ok`` records of the agent under test count; opponents' seats never do. The per-role and
per-power tables say whom they were measured against (a note naming the opponents' labels,
e.g. ``cosplay (openai:MODEL)``, and how often an LLM opponent fell back to its default move),
since a win rate means nothing without its opponent. A bad record (not UTF-8, truncated,
missing a field) is listed under the tables, one line with its path, and left out; it never
stops the report.
"""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosplay_agents.harness.games import AVALON_ROLES, DIPLOMACY_POWERS, GAMES
from cosplay_agents.harness.report import aggregate as _aggregate
from cosplay_agents.harness.report.paper_tables import (
    Values,
    fallback_table,
    keyed_table,
    main_table,
    summary_table,
)
from cosplay_agents.harness.report.plots import plot_tables
from cosplay_agents.harness.report.skills import find_banks, skill_tables
from cosplay_agents.harness.report.stats import Bounds, Summary, summarize
from cosplay_agents.harness.report.tables import Table, to_csv, to_latex, to_markdown
from cosplay_agents.harness.run.records import iter_records

__all__ = ["Report", "build_report", "build_tables", "own_counts"]

_RENDERERS = {"md": to_markdown, "csv": to_csv, "tex": to_latex}


@dataclass
class Report:
    """Tables built from a run, and where they were written."""

    tables: dict[str, Table]
    skipped: dict[str, str] = field(default_factory=dict)
    failed: int = 0
    files: list[Path] = field(default_factory=list)
    bank_errors: dict[str, str] = field(default_factory=dict)
    bad_records: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def markdown(self) -> str:
        """Every non-empty table as Markdown, with skipped games and failures called out."""
        parts = [to_markdown(t) for t in self.tables.values() if t.rows]
        for game, reason in self.skipped.items():
            parts.append(f"> **SKIPPED {game}**: {reason}\n")
        for path, error in self.bank_errors.items():
            parts.append(f"> **skill bank {path} not loaded**: {error}\n")
        for line in self.bad_records:
            parts.append(f"> **{line}** (left out; `cosplay bench` on this folder reruns it)\n")
        parts += [f"> {note}\n" for note in self.notes]
        if self.failed:
            parts.append(
                f"> **{self.failed} failed episode(s)**: see records with status 'failed'\n"
            )
        return "\n".join(parts)


class _Against:
    """Opponent labels and opponent fallbacks per agent, in agent first-seen order."""

    def __init__(self) -> None:
        self.labels: dict[str, dict[str, None]] = defaultdict(dict)
        self.fallbacks: dict[str, list[int]] = defaultdict(lambda: [0, 0])

    def add(self, agent: str, record: Mapping[str, Any]) -> None:
        """Note the opponents of one record (old records name them in ``opponents`` only)."""
        described = record.get("opponent_agents")
        if isinstance(described, Mapping) and described:
            labels = [
                str(a.get("label") or a.get("name"))
                for a in described.values()
                if isinstance(a, Mapping)
            ]
        else:
            labels = [str(name) for name in (record.get("opponents") or {}).values()]
        for label in sorted(set(labels)):
            self.labels[agent][label] = None
        counted = record.get("opponent_fallbacks")
        if isinstance(counted, Mapping):
            self.fallbacks[agent][0] += int(counted.get("fallbacks", 0))
            self.fallbacks[agent][1] += int(counted.get("decisions", 0))

    def note(self) -> str:
        """``"Opponents: scripted."``, or per agent when the rows had different opponents."""
        named = {agent: ", ".join(labels) for agent, labels in self.labels.items() if labels}
        if not named:
            return ""

        def fell_back(agents: Iterable[str]) -> str:
            fallbacks = sum(self.fallbacks[a][0] for a in agents if a in self.fallbacks)
            decisions = sum(self.fallbacks[a][1] for a in agents if a in self.fallbacks)
            return f" (fell back in {fallbacks} of {decisions} decisions)" if decisions else ""

        if len(set(named.values())) == 1:
            return f"Opponents: {next(iter(named.values()))}{fell_back(named)}."
        rows = [f"{agent} vs {labels}{fell_back([agent])}" for agent, labels in named.items()]
        return f"Opponents: {'; '.join(rows)}."


def build_tables(records: Iterable[Mapping[str, Any]], method: str = "t") -> tuple[dict, int]:
    """Aggregate records into the tables; returns ``(tables, n_failed)``."""
    main, avalon, diplomacy, summary = Values(), Values(), Values(), Values()
    against = {"avalon": _Against(), "diplomacy": _Against()}
    fallbacks: dict[str, list[int]] = defaultdict(lambda: [0, 0])
    failed = 0
    for record in records:
        agent, game = str(record["agent"]), str(record["game"])
        if record.get("status") != "ok":
            failed += 1
            summary.add(agent, f"{game}:failed", 1.0)
            continue
        spec = GAMES[game]
        counted = own_counts(record)
        if counted is not None:
            fallbacks[f"{agent} / {game}"][0] += int(counted.get("fallbacks", 0))
            fallbacks[f"{agent} / {game}"][1] += int(counted.get("decisions", 0))
        main.add(agent, game, spec.metric_value(record))
        summary.add(agent, f"{game}:return", float(record["return"]))
        summary.add(agent, f"{game}:length", float(record["length"]))
        if record.get("score") is not None:
            summary.add(agent, f"{game}:score", float(record["score"]))
        outcome = record.get("outcome", {})
        if game in against:
            against[game].add(agent, record)
        if game == "avalon":
            win = spec.metric_value(record)
            role, side = str(outcome.get("role", "")), str(outcome.get("side", ""))
            avalon.add(agent, role, win)
            avalon.add(agent, side, win)
            avalon.add(agent, "overall", win)
        elif game == "diplomacy":
            sc = spec.metric_value(record)
            diplomacy.add(agent, str(record["seat"]), sc)
            diplomacy.add(agent, "mean", sc)

    def cell(
        values: list[float] | None, bounds: Bounds = (None, None), rate: bool = False
    ) -> Summary | None:
        return summarize(values, method, bounds=bounds, rate=rate) if values else None

    win, centres = GAMES["avalon"].bounds, GAMES["diplomacy"].bounds
    tables = {
        "main": main_table(main, cell),
        "avalon": keyed_table(
            "avalon",
            "Per-role win rates for Avalon (%), 95% CI.",
            [(r, r.capitalize(), "Win Rate", side.capitalize()) for r, side in AVALON_ROLES.items()]
            + [("good", "Good Avg.", "Win Rate", "Good"), ("evil", "Evil Avg.", "Win Rate", "Evil")]
            + [("overall", "Avg.", "Win Rate", "Overall")],
            avalon,
            lambda values: cell(values, win, rate=True),
            order=["merlin", "servant", "good", "assassin", "minion", "evil", "overall"],
            supergroups=(("Avalon", 6), ("Overall", 1)),
            note=against["avalon"].note(),
        ),
        "diplomacy": keyed_table(
            "diplomacy",
            "Per-power mean supply centers (SC) for Diplomacy, 95% CI.",
            [(p, p.capitalize(), "Mean SC", "Diplomacy") for p in DIPLOMACY_POWERS]
            + [("mean", "Mean", "SC", "Overall")],
            diplomacy,
            lambda values: cell(values, centres),
            decimals=2,
            note=against["diplomacy"].note(),
        ),
        "summary": summary_table(summary, cell),
        "fallbacks": fallback_table(fallbacks),
    }
    return tables, failed


def own_counts(record: Mapping[str, Any]) -> Mapping[str, Any] | None:
    """The decision counters of the agent under test's seat (LLM agents count them), or None."""
    usage = record.get("usage")
    seat = usage.get(str(record.get("seat"))) if isinstance(usage, Mapping) else None
    counts = seat.get("counts") if isinstance(seat, Mapping) else None
    return counts if isinstance(counts, Mapping) and "decisions" in counts else None


def _read_skipped(path: Path, bad: list[str]) -> dict[str, str]:
    """``skipped.json`` (game -> reason); a bad one is listed with the bad records, not fatal."""
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:  # decode, JSON and integer-size errors alike
        bad.append(f"bad file {path}: {type(exc).__name__}: {exc}")
        return {}
    if not isinstance(data, dict):
        bad.append(f"bad file {path}: not a JSON object")
        return {}
    return {str(k): str(v) for k, v in data.items()}


def build_report(
    run_dir: str | Path,
    *,
    method: str = "t",
    formats: Iterable[str] = ("md", "csv", "tex"),
    plots: bool = True,
    banks: Iterable[str | Path] | None = None,
    aggregate: bool = False,
) -> Report:
    """Read every record of ``run_dir`` and write ``report/<table>.<fmt>`` (+ plots).

    ``banks`` are skill-bank files whose reusability and growth tables join the report (default:
    every ``RUN_DIR/skills/*.json``; see :mod:`cosplay_agents.harness.report.skills`). ``aggregate``
    adds IQMs and performance profiles (:mod:`~cosplay_agents.harness.report.aggregate`; the
    ``stats`` extra, else ``MissingStatsExtra`` before anything is written).
    """
    run_dir = Path(run_dir)
    if not (run_dir / "records").is_dir():
        raise FileNotFoundError(f"{run_dir} has no records/ folder; is it a cosplay run folder?")
    bad: list[str] = []
    records: Iterable[Mapping[str, Any]] = iter_records(run_dir, lambda b: bad.append(str(b)))
    if aggregate:  # checked before anything is written; the records are read twice
        _aggregate.require_rliable()
        records = list(records)
    tables, failed = build_tables(records, method)
    skipped = _read_skipped(run_dir / "skipped.json", bad)
    out = run_dir / "report"
    out.mkdir(parents=True, exist_ok=True)
    bank_paths = find_banks(run_dir) if banks is None else [Path(b) for b in banks]
    bank_tables, bank_plots, bank_errors = skill_tables(bank_paths, out if plots else None)
    tables.update(bank_tables)
    report = Report(
        tables=tables, skipped=skipped, failed=failed, bank_errors=bank_errors, bad_records=bad
    )
    report.files += bank_plots
    if aggregate:
        table, profile = _aggregate.build_aggregate(records, out if plots else None)
        tables["aggregate"] = table
        report.files += profile
        report.notes += [] if table.rows else [f"**aggregate not computed**: {table.note}"]
    for name, table in tables.items():
        if not table.rows:
            continue
        for fmt in formats:
            if fmt not in _RENDERERS:
                raise ValueError(f"unknown table format {fmt!r}; accepted: {', '.join(_RENDERERS)}")
            path = out / f"{name}.{fmt}"
            path.write_text(_RENDERERS[fmt](table), encoding="utf-8")
            report.files.append(path)
    if plots:
        report.files += plot_tables(tables, out)
    return report
