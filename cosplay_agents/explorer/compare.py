"""``cosplay compare``: paired differences between runs, fallback rates, settings that differ.

Two runs of the same suite differ by what was changed (a model, an adapter, an option) plus noise;
pairing episodes that share game, seat and seed removes the part of the noise the seed decides (the
deal, the tiles, the roles), so the paired difference's 95% interval (Student t from
:mod:`cosplay_agents.harness.report.stats`, or its bootstrap) is much tighter than comparing two
table cells. Agents are matched by label, else by registry name when each run has one such agent for
the game (``cosplay (fake LLM)`` against ``cosplay (openai:MODEL)``: the point of the comparison).
Fallback rates come from each record's ``usage`` counters (the decision records' per-step
``fallback`` when a record has usage without counters) and count the paired episodes only, so the
rates describe the same episodes as the difference.
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosplay_agents.core.records import DecisionRecord, RecordSchemaError
from cosplay_agents.core.trajectory import read_mcap
from cosplay_agents.explorer.runs import Run, records_root
from cosplay_agents.harness.games import GAMES
from cosplay_agents.harness.report.stats import Summary, summarize
from cosplay_agents.harness.run.records import trajectory_path

__all__ = [
    "METRICS",
    "Comparison",
    "GroupComparison",
    "Pair",
    "compare_runs",
    "episode_value",
    "finite",
    "record_settings",
]

#: What a comparison measures per episode: the table's metric, or a record field.
METRICS = ("table", "return", "score", "length")

#: Record fields that are settings (the rest describe the episode: its outcome, its seat's
#: seed, its usage; new per-episode fields must not show up as "settings that differ").
_SETTING_FIELDS = ("agent_name", "agent_options", "env_kwargs", "max_steps", "suite")
#: Co-evolution ``config.json`` fields that name places or outcomes, not settings.
_RUN_FIELDS_SKIPPED = frozenset({"run_dir", "teacher_trajectories"})


@dataclass(frozen=True)
class Pair:
    """One episode both runs played (same game, seat and seed)."""

    seat: str
    seed: int
    a: str
    b: str
    value_a: float
    value_b: float


@dataclass
class GroupComparison:
    """One game and agent of the compared runs."""

    game: str
    agent_a: str
    agent_b: str
    metric: str
    pairs: list[Pair]
    only_a: int
    only_b: int
    diff: Summary | None
    fallbacks_a: tuple[int, int] | None
    fallbacks_b: tuple[int, int] | None
    settings: list[tuple[str, str, str]] = field(default_factory=list)

    @property
    def agent(self) -> str:
        """The agent's label, or ``A -> B`` when the runs label it differently."""
        same = self.agent_a == self.agent_b
        return self.agent_a if same else f"{self.agent_a} -> {self.agent_b}"


@dataclass
class Comparison:
    """Run B against run A."""

    run_a: Run
    run_b: Run
    metric: str
    groups: list[GroupComparison]
    run_settings: list[tuple[str, str, str]]
    unmatched_a: list[tuple[str, str]]
    unmatched_b: list[tuple[str, str]]


def episode_value(record: Mapping[str, Any], metric: str) -> float | None:
    """The compared number of one ``ok`` record (``table``: the Table-1 metric)."""
    if metric == "table":
        spec = GAMES.get(str(record["game"]))
        return spec.metric_value(record) if spec is not None else float(record["return"])
    value = record.get(metric)
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value)


def _metric_name(game: str, metric: str) -> str:
    if metric != "table":
        return metric.capitalize()
    spec = GAMES.get(game)
    return spec.metric if spec is not None else "Reward"


def _flatten(prefix: str, value: Any, out: dict[str, str]) -> None:
    if isinstance(value, Mapping) and value:
        for key in sorted(value):
            _flatten(f"{prefix}.{key}", value[key], out)
    else:
        out[prefix] = value if isinstance(value, str) else json.dumps(value, sort_keys=True)
        if value is None:
            out[prefix] = "none"


def record_settings(record: Mapping[str, Any]) -> dict[str, str]:
    """The settings an episode ran under, flattened (``agent_options.llm`` -> ``fake``).

    Opponents are folded into one entry (per seat they differ by construction as the agent
    under test rotates), and the adapters the seat's usage names become ``adapters``.
    """
    out: dict[str, str] = {}
    for key in _SETTING_FIELDS:
        if key in record:
            _flatten(key, record[key], out)
    described = record.get("opponent_agents")
    if isinstance(described, Mapping) and described:
        labels = {
            json.dumps({k: a.get(k) for k in ("label", "options", "model")}, sort_keys=True)
            for a in described.values()
            if isinstance(a, Mapping)
        }
        out["opponents"] = "; ".join(sorted(labels))
    elif record.get("opponents"):
        out["opponents"] = ", ".join(sorted({str(v) for v in record["opponents"].values()}))
    usage = (record.get("usage") or {}).get(str(record.get("seat")))
    if isinstance(usage, Mapping) and isinstance(usage.get("by_adapter"), Mapping):
        out["adapters"] = ", ".join(sorted(usage["by_adapter"]))
    return out


def _fallbacks(record: Mapping[str, Any], root: Path | None) -> tuple[int, int] | None:
    """``(fallbacks, decisions)`` of the record's seat, or ``None`` for an agent without usage."""
    seat = str(record.get("seat"))
    usage = (record.get("usage") or {}).get(seat)
    if not isinstance(usage, Mapping):
        return None
    counts = usage.get("counts")
    if isinstance(counts, Mapping) and "decisions" in counts:
        return int(counts.get("fallbacks", 0)), int(counts["decisions"])
    path = trajectory_path(root, str(record["episode_id"])) if root is not None else None
    if path is None or not path.is_file():
        return None
    fallbacks = decisions = 0
    for step in read_mcap(path).steps:
        if step.agent != seat:
            continue
        try:
            decision = DecisionRecord.from_extras(step.extras)
        except RecordSchemaError:
            continue
        if decision is not None:
            decisions += 1
            fallbacks += decision.fallback
    return (fallbacks, decisions) if decisions else None


def _sum_fallbacks(values: Sequence[tuple[int, int] | None]) -> tuple[int, int] | None:
    known = [v for v in values if v is not None]
    if not known:
        return None
    return sum(f for f, _ in known), sum(d for _, d in known)


def _groups(run: Run) -> dict[str, dict[str, dict[tuple[str, int], Mapping[str, Any]]]]:
    """Game -> agent label -> (seat, seed) -> ``ok`` record (the first, if a folder has two)."""
    out: dict[str, dict[str, dict[tuple[str, int], Mapping[str, Any]]]] = defaultdict(
        lambda: defaultdict(dict)
    )
    for record in run.records:
        if record.get("status") == "ok":
            key = (str(record["seat"]), int(record["seed"]))
            out[str(record["game"])][str(record["agent"])].setdefault(key, record)
    return out


def _agent_name(episodes: Mapping[tuple[str, int], Mapping[str, Any]]) -> str:
    return str(next(iter(episodes.values())).get("agent_name", ""))


def _match_agents(
    a: Mapping[str, Mapping[tuple[str, int], Any]], b: Mapping[str, Mapping[tuple[str, int], Any]]
) -> list[tuple[str, str]]:
    """Agent label pairs: same label, else the one agent of a registry name on each side."""
    matched = [(label, label) for label in a if label in b]
    rest_a = [label for label in a if label not in b]
    rest_b = [label for label in b if label not in a]
    by_name_a: dict[str, list[str]] = defaultdict(list)
    by_name_b: dict[str, list[str]] = defaultdict(list)
    for label in rest_a:
        by_name_a[_agent_name(a[label])].append(label)
    for label in rest_b:
        by_name_b[_agent_name(b[label])].append(label)
    for name, labels in by_name_a.items():
        if name and len(labels) == 1 and len(by_name_b.get(name, [])) == 1:
            matched.append((labels[0], by_name_b[name][0]))
    return matched


def _settings_diff(
    a: Sequence[Mapping[str, Any]], b: Sequence[Mapping[str, Any]]
) -> list[tuple[str, str, str]]:
    """``(setting, A's values, B's values)`` for every setting whose values differ."""
    values_a: dict[str, set[str]] = defaultdict(set)
    values_b: dict[str, set[str]] = defaultdict(set)
    for records, values in ((a, values_a), (b, values_b)):
        for record in records:
            for key, value in record_settings(record).items():
                values[key].add(value)
    keys = sorted(set(values_a) | set(values_b))

    def shown(values: set[str]) -> str:
        return ", ".join(sorted(values)) if values else "(unset)"

    return [
        (key, shown(values_a.get(key, set())), shown(values_b.get(key, set())))
        for key in keys
        if values_a.get(key, set()) != values_b.get(key, set())
    ]


def _run_settings(a: Run, b: Run) -> list[tuple[str, str, str]]:
    """Run-level differences: co-evolution settings and the games skipped."""
    flat_a: dict[str, str] = {}
    flat_b: dict[str, str] = {}
    for run, flat in ((a, flat_a), (b, flat_b)):
        flat["kind"] = run.kind
        for key, value in run.config.items():
            if key not in _RUN_FIELDS_SKIPPED:
                _flatten(f"config.{key}", value, flat)
        flat["skipped"] = ", ".join(sorted(run.skipped)) or "(none)"
    return [
        (key, flat_a.get(key, "(unset)"), flat_b.get(key, "(unset)"))
        for key in sorted(set(flat_a) | set(flat_b))
        if flat_a.get(key) != flat_b.get(key)
    ]


def compare_runs(a: Run, b: Run, metric: str = "table", method: str = "t") -> Comparison:
    """Pair the episodes of ``b`` with those of ``a`` and summarise ``b - a`` per game and agent."""
    if metric not in METRICS:
        raise ValueError(f"unknown metric {metric!r}; accepted: {', '.join(METRICS)}")
    groups_a, groups_b = _groups(a), _groups(b)
    root_a, root_b = records_root(a.path), records_root(b.path)
    out: list[GroupComparison] = []
    matched_a: set[tuple[str, str]] = set()
    matched_b: set[tuple[str, str]] = set()
    for game in [g for g in GAMES if g in groups_a and g in groups_b]:
        for label_a, label_b in _match_agents(groups_a[game], groups_b[game]):
            matched_a.add((game, label_a))
            matched_b.add((game, label_b))
            eps_a, eps_b = groups_a[game][label_a], groups_b[game][label_b]
            pairs = []
            for key in sorted(set(eps_a) & set(eps_b)):
                va, vb = episode_value(eps_a[key], metric), episode_value(eps_b[key], metric)
                if va is not None and vb is not None:
                    ida, idb = str(eps_a[key]["episode_id"]), str(eps_b[key]["episode_id"])
                    pairs.append(Pair(key[0], key[1], ida, idb, va, vb))
            paired = {(p.seat, p.seed) for p in pairs}
            diffs = [p.value_b - p.value_a for p in pairs]
            out.append(
                GroupComparison(
                    game=game,
                    agent_a=label_a,
                    agent_b=label_b,
                    metric=_metric_name(game, metric),
                    pairs=pairs,
                    only_a=len(set(eps_a) - paired),
                    only_b=len(set(eps_b) - paired),
                    diff=summarize(diffs, method) if diffs else None,
                    fallbacks_a=_sum_fallbacks([_fallbacks(eps_a[k], root_a) for k in paired]),
                    fallbacks_b=_sum_fallbacks([_fallbacks(eps_b[k], root_b) for k in paired]),
                    settings=_settings_diff(
                        [eps_a[k] for k in paired] or list(eps_a.values()),
                        [eps_b[k] for k in paired] or list(eps_b.values()),
                    ),
                )
            )
    return Comparison(
        run_a=a,
        run_b=b,
        metric=metric,
        groups=out,
        run_settings=_run_settings(a, b),
        unmatched_a=sorted({(g, lab) for g, d in groups_a.items() for lab in d} - matched_a),
        unmatched_b=sorted({(g, lab) for g, d in groups_b.items() for lab in d} - matched_b),
    )


def finite(value: float) -> float | None:
    """``value``, or ``None`` for NaN (JSON has no NaN; an interval of one pair has no width)."""
    return None if math.isnan(value) else value
