"""How a :class:`~cosplay_agents.explorer.compare.Comparison` is printed and shipped to the site.

The terminal table and the explorer's comparison view are made from the same numbers here,
so ``cosplay compare`` and the page cannot disagree; the site form adds, per pair, the site
keys of both episodes so each row opens them.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping
from typing import Any

from cosplay_agents.explorer.compare import Comparison, GroupComparison, finite

__all__ = ["comparison_payload", "format_fallbacks", "format_number", "render_comparison"]


def format_number(value: float | None, signed: bool = False) -> str:
    """Two decimals below 10, one above; ``-`` for none."""
    if value is None:
        return "-"
    text = f"{value:+.2f}" if signed else f"{value:.2f}"
    if abs(value) >= 10:
        text = f"{value:+.1f}" if signed else f"{value:.1f}"
    return text


def format_fallbacks(counts: tuple[int, int] | None) -> str:
    """``"7.5% (3/40)"``, or ``-`` for an agent that counts no fallbacks (a baseline)."""
    if counts is None or counts[1] == 0:
        return "-"
    fallbacks, decisions = counts
    return f"{100.0 * fallbacks / decisions:.1f}% ({fallbacks}/{decisions})"


def _mean(values: list[float]) -> float | None:
    return sum(values) / len(values) if values else None


def _diff_cells(group: GroupComparison) -> tuple[str, str]:
    """``("+2.00 ± 5.08", "[-3.08, 7.08]")`` (one pair: its difference, no interval)."""
    diff = group.diff
    if diff is None:
        return "-", "-"
    half = finite(diff.half_width)
    if half is None:
        return format_number(diff.mean, signed=True), "-"
    interval = f"[{format_number(diff.low)}, {format_number(diff.high)}]"
    return f"{format_number(diff.mean, signed=True)} ± {format_number(half)}", interval


def render_comparison(comp: Comparison) -> str:
    """The comparison as Markdown: the paired table, unpaired agents, the settings that differ."""
    a, b = comp.run_a, comp.run_b
    lines = [
        f"**{b.label} (B) against {a.label} (A)**: episodes paired on game, seat and seed; "
        "B - A with its 95% CI.",
        "",
        f"A = {a.path} ({a.kind}, {len(a.records)} records); "
        f"B = {b.path} ({b.kind}, {len(b.records)} records)",
        "",
    ]
    if comp.groups:
        lines += [
            "| Game | Agent | Metric | Pairs | A | B | B - A | 95% CI "
            "| Fallbacks A | Fallbacks B |",
            "|:---|:---|:---|:---:|:---:|:---:|:---:|:---:|:---:|:---:|",
        ]
        for g in comp.groups:
            diff, interval = _diff_cells(g)
            mean_a = _mean([p.value_a for p in g.pairs])
            mean_b = _mean([p.value_b for p in g.pairs])
            lines.append(
                f"| {g.game} | {g.agent} | {g.metric} | {len(g.pairs)} | "
                f"{format_number(mean_a)} | {format_number(mean_b)} | {diff} | {interval} | "
                f"{format_fallbacks(g.fallbacks_a)} | {format_fallbacks(g.fallbacks_b)} |"
            )
    else:
        lines.append("No game and agent appears in both runs.")
    unpaired = [
        f"{g.game} / {g.agent}: {g.only_a} only in A, {g.only_b} only in B"
        for g in comp.groups
        if g.only_a or g.only_b
    ]
    for side, unmatched in (("A", comp.unmatched_a), ("B", comp.unmatched_b)):
        if unmatched:
            unpaired.append(f"only in {side}: " + ", ".join(f"{g} / {a}" for g, a in unmatched))
    if unpaired:
        lines += ["", "Unpaired episodes:", *[f"- {line}" for line in unpaired]]
    lines += ["", *_settings_lines(comp)]
    return "\n".join(lines) + "\n"


def _settings_lines(comp: Comparison) -> list[str]:
    """Differing settings, each listed once with the games and agents it applies to."""
    where: dict[tuple[str, str, str], list[str]] = defaultdict(list)
    for g in comp.groups:
        for setting in g.settings:
            where[setting].append(f"{g.game} / {g.agent}")
    lines = [f"- {key}: A {va} | B {vb}" for key, va, vb in comp.run_settings]
    for (key, va, vb), groups in where.items():
        scope = "every pair" if len(groups) == len(comp.groups) else "; ".join(groups)
        lines.append(f"- {key}: A {va} | B {vb} ({scope})")
    if not lines:
        return ["Settings: the same in both runs."]
    return ["Settings that differ:", *lines]


def comparison_payload(
    comp: Comparison, keys_a: Mapping[str, str], keys_b: Mapping[str, str]
) -> dict[str, Any]:
    """The comparison for the site; ``keys_*`` map episode ids to site keys of each run."""
    groups = []
    for g in comp.groups:
        diff, interval = _diff_cells(g)
        groups.append(
            {
                "game": g.game,
                "agent": g.agent,
                "metric": g.metric,
                "n": len(g.pairs),
                "mean_a": _mean([p.value_a for p in g.pairs]),
                "mean_b": _mean([p.value_b for p in g.pairs]),
                "diff": diff,
                "interval": interval,
                "only_a": g.only_a,
                "only_b": g.only_b,
                "fallbacks_a": format_fallbacks(g.fallbacks_a),
                "fallbacks_b": format_fallbacks(g.fallbacks_b),
                "settings": [list(s) for s in g.settings],
                "pairs": [
                    {
                        "seat": p.seat,
                        "seed": p.seed,
                        "a": keys_a.get(p.a),
                        "b": keys_b.get(p.b),
                        "value_a": p.value_a,
                        "value_b": p.value_b,
                    }
                    for p in g.pairs
                ],
            }
        )
    return {
        "a": comp.run_a.label,
        "b": comp.run_b.label,
        "metric": comp.metric,
        "groups": groups,
        "run_settings": [list(s) for s in comp.run_settings],
        "unmatched_a": [list(x) for x in comp.unmatched_a],
        "unmatched_b": [list(x) for x in comp.unmatched_b],
        "text": render_comparison(comp),
    }
