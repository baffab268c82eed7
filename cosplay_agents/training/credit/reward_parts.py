"""Plain-data inputs and small helpers of :mod:`cosplay_agents.training.credit.rewards`.

Kept apart so the reward module reads as the paper's list of rewards, and so the decision
agent can reuse :func:`literal_holds` / :func:`satisfied_effects` to track contract progress
the same way the action-taking reward scores it.
"""

from __future__ import annotations

import math
import re
from collections.abc import Collection, Iterable, Mapping
from dataclasses import dataclass, field

__all__ = [
    "CuratorDecision",
    "Reward",
    "SegmentAssignment",
    "f1_score",
    "literal_holds",
    "number_citations",
    "satisfied_effects",
    "squash",
]

Predicates = Mapping[str, bool | int | str]

_OPERATIONS = frozenset({"materialize", "merge", "split", "retire", "refine"})
_VERDICTS = frozenset({"approve", "veto", "defer"})
_NUMBER = re.compile(r"(?<![\w.])-?\d+(?:\.\d+)?%?")


def squash(x: float) -> float:
    """Map any real to ``(-1, 1)`` smoothly (``tanh``), so unbounded scores get a scale."""
    return math.tanh(x)


def f1_score(predicted: Collection[str], observed: Collection[str]) -> float:
    """F1 of two literal sets; two empty sets agree perfectly (1.0)."""
    p, o = set(predicted), set(observed)
    if not p and not o:
        return 1.0
    hit = len(p & o)
    return 2.0 * hit / (len(p) + len(o))


def _value_holds(literal: str, state: Predicates) -> bool:
    key, eq, value = literal.partition("=")
    if eq:
        return key in state and str(state[key]) == value and not isinstance(state[key], bool)
    return state.get(literal) is True


def literal_holds(signed: str, start: Predicates, now: Predicates) -> bool:
    """Whether a signed contract literal is satisfied going from ``start`` to ``now``.

    ``+key:up`` / ``+key:down`` hold when the integer predicate rose / fell; ``+lit`` holds
    when ``lit`` is true now and was not at the start; ``-lit`` holds when ``lit`` held at the
    start and no longer does.

    Raises:
        ValueError: the literal has no ``+`` / ``-`` sign.
    """
    if not signed or signed[0] not in "+-":
        raise ValueError(f"a contract literal starts with '+' or '-', got {signed!r}")
    sign, lit = signed[0], signed[1:]
    if sign == "+" and (lit.endswith(":up") or lit.endswith(":down")):
        key, _, trend = lit.rpartition(":")
        a, b = start.get(key), now.get(key)
        if not all(isinstance(v, int) and not isinstance(v, bool) for v in (a, b)):
            return False
        return b > a if trend == "up" else b < a  # type: ignore[operator]
    if sign == "+":
        return _value_holds(lit, now) and not _value_holds(lit, start)
    return _value_holds(lit, start) and not _value_holds(lit, now)


def satisfied_effects(contract: Iterable[str], start: Predicates, now: Predicates) -> set[str]:
    """The contract literals satisfied from the skill's start state to ``now``."""
    return {lit for lit in contract if literal_holds(lit, start, now)}


@dataclass(frozen=True)
class SegmentAssignment:
    """One decoded segment: its reward, length and the skill it was assigned to.

    Attributes:
        reward: env reward summed over the segment.
        length: number of steps.
        skill_id: assigned skill, or ``None`` for "new skill".
        quality: the assigned skill's quality in ``[0, 1]`` (ignored for new skills).
    """

    reward: float
    length: int
    skill_id: str | None
    quality: float = 0.0

    @property
    def is_new(self) -> bool:
        """The segment was labelled as a new skill."""
        return self.skill_id is None


@dataclass(frozen=True)
class CuratorDecision:
    """One curator verdict on one proposed bank operation, with the evidence it was shown.

    Attributes:
        operation: ``materialize``, ``merge``, ``split``, ``retire`` or ``refine``.
        verdict: ``approve``, ``veto`` or ``defer``.
        quality: continuous quality in ``[0, 1]`` of the skill the operation yields (for
            ``retire``: of the skill to retire).
        support: instances behind the skill.
        pass_rate: contract pass rate of the skill.
        reason: the curator's free-text justification.
        evidence: the numbers the curator was shown, by name.
    """

    operation: str
    verdict: str
    quality: float
    support: int = 0
    pass_rate: float = 0.0
    reason: str = ""
    evidence: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.operation not in _OPERATIONS:
            raise ValueError(
                f"operation must be one of {sorted(_OPERATIONS)}, got {self.operation!r}"
            )
        if self.verdict not in _VERDICTS:
            raise ValueError(f"verdict must be one of {sorted(_VERDICTS)}, got {self.verdict!r}")
        if not 0.0 <= self.quality <= 1.0:
            raise ValueError(f"quality must be in [0, 1], got {self.quality}")


def number_citations(reason: str, evidence: Iterable[float], tol: float = 0.01) -> tuple[int, int]:
    """Count the numbers in ``reason`` that match some evidence value, and those that match none.

    ``"85%"`` matches 0.85; ``"0.85"`` and ``"0.853"`` match 0.853 within ``tol`` (relative for
    large values). Each evidence value is credited at most once, so repeating a number earns
    nothing.
    """
    pool = [float(v) for v in evidence]
    matched = fabricated = 0
    for token in _NUMBER.findall(reason):
        value = float(token.rstrip("%"))
        candidates = [value / 100.0, value] if token.endswith("%") else [value]
        hit = next(
            (
                i
                for i, ev in enumerate(pool)
                for c in candidates
                if abs(c - ev) <= max(tol, tol * abs(ev))
            ),
            None,
        )
        if hit is None:
            fabricated += 1
        else:
            matched += 1
            pool.pop(hit)
    return matched, fabricated


@dataclass(frozen=True)
class Reward:
    """A scalar reward and the weighted terms it is the sum of."""

    total: float
    terms: dict[str, float] = field(default_factory=dict)

    @classmethod
    def of(cls, **terms: float) -> Reward:
        """Build from weighted terms; ``total`` is their sum."""
        clean = {k: float(v) for k, v in terms.items()}
        return cls(float(sum(clean.values())), clean)
