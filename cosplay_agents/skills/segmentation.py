"""Stage 2 of the skill-bank agent: segment a sequence and label each segment.

Given the stage-1 candidates, choose the subset of boundaries and a label per segment (an
existing skill or :data:`NEW`) that maximise a total score, by dynamic programming over the
candidate positions (a semi-Markov Viterbi decode; the label of a segment is maximised inside
the segment score). A segment ``[i, j)`` labelled with skill ``k`` scores::

    L * w_fit * F1(effects, contract_k) + w_dur * prior_k(L) + w_support * support_k

and labelled :data:`NEW`::

    L * w_fit * new_fit - new_penalty + w_dur * prior_game(L)

where ``L = j - i``, ``F1`` is the overlap of the segment's signed added / deleted literals
(over keys that do not flicker in the sequence: a key changing nearly every step says nothing
about which skill ran) with the skill's contract, ``prior(L) = -((L - mu) / sigma)^2 / 2`` is a
Gaussian log-density duration prior (relative to its peak), ``support_k`` grows with the
skill's instance count and each boundary placed at a candidate earns ``w_boundary * score``.
The fit term scales with the segment's length, so splitting never inflates the explained total:
a cut pays off only when the parts fit better than the whole, when the boundary evidence is
strong, or when the durations become more typical.

Only skills sharing at least one literal with a segment are scored, found through an inverted
index literal -> skills, so decoding cost grows with how many skills *overlap* a segment rather
than with the bank size. Each segment reports a confidence (softmax probability of its label
among the scored labels) and a margin (best minus runner-up score); low-margin segments can be
re-ranked by an LLM through any :class:`~cosplay_agents.core.chat.ChatBackend`.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from cosplay_agents.skills.bank import Skill
from cosplay_agents.skills.boundaries import Candidate
from cosplay_agents.skills.effects import SeatSequence, dominant, intention_tag, segment_effects
from cosplay_agents.skills.llm_hooks import StageLLM, choose

__all__ = [
    "DURATION_PRIORS",
    "NEW",
    "Segment",
    "SegmentationConfig",
    "SkillIndex",
    "segment_sequence",
]

#: Label of a segment that no existing skill explains well enough.
NEW = "new"

#: Per-game (mean, std) segment length in steps, from the reference implementation's priors.
DURATION_PRIORS: dict[str, tuple[float, float]] = {
    "tetris": (8.0, 5.0),
    "candy": (12.0, 6.0),
    "2048": (18.0, 10.0),
    "avalon": (12.0, 6.0),
    "diplomacy": (18.0, 10.0),
    "mario": (10.0, 6.0),
}


@dataclass(frozen=True)
class SegmentationConfig:
    """Weights of the segment score.

    Attributes:
        w_fit: weight of the per-step contract fit (the main evidence, so 1).
        new_fit: per-step fit credited to :data:`NEW`; an existing skill must explain a segment
            with F1 above this (0.5: it must match more than it misses) to beat "new".
        new_penalty: one-off cost of a :data:`NEW` segment, so unexplained behaviour is not cut
            into pieces without boundary evidence (0.6: with ``w_boundary`` 2 a cut needs a
            candidate score > 0.3, so a flip (0.5), an intention change or a skill switch
            (0.4) each suffices on its own, a lone reward spike (0.25) does not).
        w_duration: weight of the duration prior (the reference's 0.3).
        w_support: bonus for a well-supported skill, scaled to [0, w_support] by log support
            relative to the best-supported skill (small: a tie-breaker, as in the paper).
        w_boundary: reward per boundary placed, times the candidate's stage-1 score.
        default_prior: (mean, std) duration when the game has no entry in DURATION_PRIORS.
        min_sigma: floor on a skill's duration std, so one-instance skills are not rigid.
        max_segment_len: longest segment considered, in steps.
        max_hops: most candidates a segment may span, bounding the decode to O(C * max_hops).
        temperature: softmax temperature of the confidence.
        rerank_margin: segments with a smaller margin go to the LLM re-ranker, if one is set.
        rerank_top_k: labels shown to the re-ranker.
    """

    w_fit: float = 1.0
    new_fit: float = 0.5
    new_penalty: float = 0.6
    w_duration: float = 0.3
    w_support: float = 0.3
    w_boundary: float = 2.0
    default_prior: tuple[float, float] = (12.0, 6.0)
    min_sigma: float = 2.0
    max_segment_len: int = 64
    max_hops: int = 16
    temperature: float = 1.0
    rerank_margin: float = 0.5
    rerank_top_k: int = 3


@dataclass(frozen=True)
class Segment:
    """One decoded segment ``[start, end)`` of a seat sequence.

    Attributes:
        start: first step.
        end: one past the last step.
        label: skill id, or :data:`NEW`.
        score: the segment's score under its label.
        confidence: softmax probability of the label among the scored labels.
        margin: score of the label minus the best other label (``inf`` if none was scored).
        add: literals the segment added.
        delete: literals it deleted.
        pre: literals holding at its start (flickering keys excluded).
        ret: sum of rewards.
        actions: action name -> count.
        intention: dominant intention tag.
        reranked: whether an LLM re-ranker chose the label.
    """

    start: int
    end: int
    label: str
    score: float
    confidence: float
    margin: float
    add: tuple[str, ...]
    delete: tuple[str, ...]
    pre: tuple[str, ...]
    ret: float
    actions: dict[str, int]
    intention: str
    reranked: bool = False

    def literals(self) -> frozenset[str]:
        """Signed observed effects."""
        return frozenset([f"+{a}" for a in self.add] + [f"-{d}" for d in self.delete])


class SkillIndex:
    """Active skills with precomputed contract literals and an inverted literal index."""

    def __init__(self, skills: Sequence[Skill], config: SegmentationConfig) -> None:
        self.skills = [s for s in skills if s.active and s.contract.clauses]
        self.literals = [s.contract.literals() for s in self.skills]
        self.by_literal: dict[str, list[int]] = {}
        for k, lits in enumerate(self.literals):
            for lit in lits:
                self.by_literal.setdefault(lit, []).append(k)
        top = max((len(s.instances) for s in self.skills), default=0)
        self.support = [
            config.w_support * math.log1p(len(s.instances)) / math.log1p(top) if top else 0.0
            for s in self.skills
        ]
        self.prior: list[tuple[float, float]] = []
        for s in self.skills:
            lengths = [i.length for i in s.instances] or [s.protocol.expected_duration]
            mu = sum(lengths) / len(lengths)
            var = sum((x - mu) ** 2 for x in lengths) / len(lengths)
            self.prior.append((mu, max(config.min_sigma, math.sqrt(var), 0.25 * mu)))

    def overlapping(self, lits: frozenset[str]) -> Counter[int]:
        """Skill positions -> number of shared literals, for skills sharing at least one."""
        hits: Counter[int] = Counter()
        for lit in lits:
            for k in self.by_literal.get(lit, ()):
                hits[k] += 1
        return hits


def _prior(length: int, mu: float, sigma: float) -> float:
    z = (length - mu) / sigma
    return -0.5 * z * z


def _label_scores(
    lits: frozenset[str],
    length: int,
    index: SkillIndex,
    game_prior: tuple[float, float],
    cfg: SegmentationConfig,
) -> list[tuple[float, str]]:
    """Scores of every label worth considering for one segment, best first."""
    new = length * cfg.w_fit * cfg.new_fit - cfg.new_penalty
    out = [(new + cfg.w_duration * _prior(length, *game_prior), NEW)]
    for k, shared in index.overlapping(lits).items():
        f1 = 2.0 * shared / (len(lits) + len(index.literals[k]))
        mu, sigma = index.prior[k]
        score = length * cfg.w_fit * f1 + cfg.w_duration * _prior(length, mu, sigma)
        out.append((score + index.support[k], index.skills[k].skill_id))
    out.sort(key=lambda x: (-x[0], x[1]))
    return out


def segment_sequence(
    seq: SeatSequence,
    candidates: Sequence[Candidate],
    index: SkillIndex,
    flicker: frozenset[str] = frozenset(),
    config: SegmentationConfig | None = None,
    reranker: StageLLM | None = None,
) -> list[Segment]:
    """Decode ``seq`` into labelled segments covering every step exactly once."""
    cfg = config or SegmentationConfig()
    n = len(seq)
    if n == 0:
        return []
    game_prior = DURATION_PRIORS.get(seq.game, cfg.default_prior)
    positions = [0] + [c.t for c in candidates if 0 < c.t < n] + [n]
    bonus = [0.0] + [cfg.w_boundary * c.score for c in candidates if 0 < c.t < n] + [0.0]
    m = len(positions)
    best = [-math.inf] * m
    back = [0] * m
    labels: dict[tuple[int, int], list[tuple[float, str]]] = {}
    effects: dict[tuple[int, int], tuple[frozenset[str], frozenset[str]]] = {}
    best[0] = 0.0
    for j in range(1, m):
        for i in range(max(0, j - cfg.max_hops), j):
            length = positions[j] - positions[i]
            if length > cfg.max_segment_len and i != j - 1:
                continue
            if best[i] == -math.inf:
                continue
            add, delete = segment_effects(
                seq.states[positions[i]], seq.states[positions[j]], flicker
            )
            lits = frozenset([f"+{a}" for a in add] + [f"-{d}" for d in delete])
            scored = _label_scores(lits, length, index, game_prior, cfg)
            labels[(i, j)] = scored
            effects[(i, j)] = (add, delete)
            total = best[i] + scored[0][0] + bonus[i]
            if total > best[j]:
                best[j], back[j] = total, i
    cuts = [m - 1]
    while cuts[-1] != 0:
        cuts.append(back[cuts[-1]])
    cuts.reverse()
    out = []
    for i, j in zip(cuts, cuts[1:], strict=False):
        start, end = positions[i], positions[j]
        add, delete = effects[(i, j)]
        out.append(_build(seq, start, end, labels[(i, j)], add, delete, flicker, cfg, reranker))
    return out


def _build(
    seq: SeatSequence,
    start: int,
    end: int,
    scored: list[tuple[float, str]],
    add: frozenset[str],
    delete: frozenset[str],
    flicker: frozenset[str],
    cfg: SegmentationConfig,
    reranker: StageLLM | None,
) -> Segment:
    top_score, label = scored[0]
    margin = top_score - scored[1][0] if len(scored) > 1 else math.inf
    reranked = False
    if reranker is not None and len(scored) > 1 and margin < cfg.rerank_margin:
        options = [lab for _, lab in scored[: cfg.rerank_top_k]]
        context = {
            "stage": "segmentation",
            "options": [{"label": lab, "score": sc} for sc, lab in scored[: cfg.rerank_top_k]],
            "reward": float(sum(s.reward for s in seq.steps[start:end])),
            "length": end - start,
            "default": label,
        }
        picked = _rerank(reranker, seq, start, end, add, delete, options, context)
        if picked is not None and picked != label:
            label, reranked = picked, True
            top_score = next(s for s, lab in scored if lab == picked)
    logits = [s / cfg.temperature for s, _ in scored]
    peak = max(logits)
    norm = sum(math.exp(x - peak) for x in logits)
    confidence = math.exp(top_score / cfg.temperature - peak) / norm
    steps = seq.steps[start:end]
    pre = sorted(
        (f"{k}={v}" if not isinstance(v, bool) else k)
        for k, v in seq.states[start].items()
        if k not in flicker and v is not False
    )
    return Segment(
        start=start,
        end=end,
        label=label,
        score=round(top_score, 9),
        confidence=round(confidence, 9),
        margin=round(margin, 9) if math.isfinite(margin) else math.inf,
        add=tuple(sorted(add)),
        delete=tuple(sorted(delete)),
        pre=tuple(pre),
        ret=float(sum(s.reward for s in steps)),
        actions=dict(sorted(Counter(s.action_name for s in steps).items())),
        intention=dominant([intention_tag(s) for s in steps]),
        reranked=reranked,
    )


def _rerank(
    backend: StageLLM,
    seq: SeatSequence,
    start: int,
    end: int,
    add: frozenset[str],
    delete: frozenset[str],
    options: list[str],
    context: dict[str, Any] | None = None,
) -> str | None:
    """Ask the re-ranker which label fits the segment; ``None`` if its answer is unusable."""
    effects = ", ".join([f"+{a}" for a in sorted(add)] + [f"-{d}" for d in sorted(delete)])
    actions = ", ".join(s.action_name for s in seq.steps[start:end])
    prompt = (
        f"Game: {seq.game}. A segment of {end - start} steps (actions: {actions}) "
        f"changed: {effects or 'nothing'}.\nWhich label explains it best? "
        f"Options: {', '.join(options)}. Answer with one option only."
    )
    messages = [{"role": "user", "content": prompt}]
    return choose(backend, messages, options, function="segmentation", context=context)
