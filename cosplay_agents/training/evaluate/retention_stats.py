"""The intervals of ``cosplay retention``: scores and drops with 95 % CIs, per task and metric.

Kept apart from the lm-eval driver (:mod:`cosplay_agents.training.evaluate.retention`, whose
docstring says which interval each case gets) because this part is pure arithmetic on lm-eval's
result dictionaries, testable without a model.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from statistics import NormalDist
from typing import Any

from cosplay_agents.harness.report.stats import t_ci

__all__ = ["compare"]

_Z95 = NormalDist().inv_cdf(0.975)


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def _clip(ci: list[float], low: float | None) -> list[float | None]:
    """``ci`` as JSON (``None`` where undefined), clipped to ``[low, 1]`` when ``low`` is set."""
    if low is not None:
        ci = [min(max(x, low), 1.0) if math.isfinite(x) else x for x in ci]
    return [_finite(x) for x in ci]


def _interval(values: Sequence[float]) -> dict[str, Any]:
    """Mean and 95 % CI of per-sample scores (Wilson for 0/1 scores, else Student t)."""
    n = len(values)
    mean = sum(values) / n
    if all(v in (0.0, 1.0) for v in values):
        centre = (mean + _Z95**2 / (2 * n)) / (1 + _Z95**2 / n)
        half = _Z95 * math.sqrt(mean * (1 - mean) / n + _Z95**2 / (4 * n * n)) / (1 + _Z95**2 / n)
        return {"score": mean, "ci95": [centre - half, centre + half], "method": "wilson"}
    s = t_ci(values)
    unit = all(0 <= v <= 1 for v in values)
    return {"score": mean, "ci95": _clip([s.low, s.high], 0.0 if unit else None), "method": "t"}


def _per_sample(samples: Sequence[dict[str, Any]], metric: str, filt: str) -> dict[int, float]:
    """doc_id -> score of ``metric`` under filter ``filt``; empty when a score is not a number."""
    mine = [s for s in samples if s.get("filter") == filt]
    if not all(isinstance(s.get(metric), int | float) for s in mine):
        return {}
    return {int(s["doc_id"]): float(s[metric]) for s in mine}


def _leaves(name: str, groups: dict[str, list[str]]) -> list[str]:
    return [leaf for sub in groups.get(name, []) for leaf in _leaves(sub, groups)] or [name]


def _pairs(
    base: dict[str, Any], adapted: dict[str, Any], leaves: list[str], metric: str, filt: str
) -> list[tuple[str, int, float, float]]:
    """(task, doc_id, base score, adapter score) over ``leaves``; empty if any cannot pair."""
    out: list[tuple[str, int, float, float]] = []
    for leaf in leaves:
        b = _per_sample(base.get("samples", {}).get(leaf, []), metric, filt)
        a = _per_sample(adapted.get("samples", {}).get(leaf, []), metric, filt)
        if not b or b.keys() != a.keys():
            return []
        out += [(leaf, d, b[d], a[d]) for d in sorted(b)]
    return out


def compare(
    base: dict[str, Any], adapted: dict[str, Any]
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Per task and metric: base, adapter and drop with their 95 % CIs; the paired samples."""
    groups = {k: list(v) for k, v in (base.get("group_subtasks") or {}).items()}
    out: dict[str, Any] = {}
    samples: list[dict[str, Any]] = []
    for task, scores in base["results"].items():
        leaves = _leaves(task, groups)
        row: dict[str, Any] = {"metrics": {}, "group": task in groups}
        for key, value in scores.items():
            if "," not in key or "_stderr," in key or not isinstance(value, int | float):
                continue
            metric, filt = key.split(",", 1)
            higher = bool(base.get("higher_is_better", {}).get(task, {}).get(metric, True))
            sign = 1.0 if higher else -1.0
            pairs = _pairs(base, adapted, leaves, metric, filt)
            mean = sum(p[2] for p in pairs) / len(pairs) if pairs else math.nan
            unit = bool(pairs) and all(0 <= x <= 1 for p in pairs for x in p[2:])
            if math.isclose(mean, float(value), abs_tol=1e-9):  # the score is their mean
                s = t_ci([sign * (p[2] - p[3]) for p in pairs])
                entry = {
                    "base": _interval([p[2] for p in pairs]),
                    "adapter": _interval([p[3] for p in pairs]),
                    "drop": {
                        "score": s.mean,
                        "ci95": _clip([s.low, s.high], -1.0 if unit else None),
                        "method": "paired t",
                    },
                    "n": len(pairs),
                }
                row["n"] = len(pairs)
                if task not in groups:
                    samples += [
                        {"task": t, "metric": key, "doc_id": d, "base": b, "adapter": a}
                        for t, d, b, a in pairs
                    ]
            else:
                entry = _from_stderr(scores, adapted["results"][task], key, sign, unit)
            entry["higher_is_better"] = higher
            row["metrics"][key] = entry
        row["outputs_changed"] = _outputs_changed(base, adapted, leaves)
        if row["metrics"]:  # a group without an aggregate has no score of its own
            out[task] = row
    return out, samples


def _from_stderr(
    base: dict[str, Any], adapted: dict[str, Any], key: str, sign: float, unit: bool
) -> dict[str, Any]:
    """CIs from lm-eval's stderr, for a score that is not the mean of pairable per-sample ones.

    ``unit``: every per-sample score lies in [0, 1], so the intervals are clipped to the range.
    """
    metric, filt = key.split(",", 1)
    se_key = f"{metric}_stderr,{filt}"
    b, a = float(base[key]), float(adapted[key])
    se_b, se_a = (
        float(s[se_key]) if isinstance(s.get(se_key), int | float) else math.nan
        for s in (base, adapted)
    )

    def band(x: float, se: float, low: float | None, method: str) -> dict[str, Any]:
        ci = _clip([x - _Z95 * se, x + _Z95 * se], low)
        return {"score": x, "ci95": ci, "method": method}

    floor = 0.0 if unit else None
    return {
        "base": band(b, se_b, floor, "stderr"),
        "adapter": band(a, se_a, floor, "stderr"),
        "drop": band(
            sign * (b - a), math.hypot(se_b, se_a), -1.0 if unit else None, "stderr, unpaired"
        ),
    }


def _outputs_changed(base: dict[str, Any], adapted: dict[str, Any], leaves: list[str]) -> int:
    """Documents whose raw model output (log-likelihoods, text) differs under the adapter.

    It shows the adapter was applied even where a score cannot move (a model too weak to get
    any answer right); 0 everywhere means the adapter is the identity (zero LoRA weights).
    """
    changed = 0
    for leaf in leaves:
        raw = {
            which: {
                s["doc_id"]: s["resps"]
                for s in doc.get("samples", {}).get(leaf, [])
                if s["filter"] == doc["samples"][leaf][0]["filter"]
            }
            for which, doc in (("base", base), ("adapter", adapted))
        }
        changed += sum(1 for d, out in raw["base"].items() if raw["adapter"].get(d) != out)
    return changed
