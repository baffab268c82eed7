"""Skill retrieval: which skills of the bank fit the current state and intention.

Each active skill is scored on three things (COS-PLAY section 4.1):

* **relevance**: BM25 of the query (game, intention, state summary) against the skill's
  protocol text (name, category, summary, plan, criteria, contract literals), divided by the
  best BM25 among the candidates so it lies in ``[0, 1]``;
* **applicability**: how well the skill's preconditions and contract fit the current
  predicates, in ``[-1, 1]`` (see :func:`applicability`);
* **exploration**: a UCB bonus ``sqrt(ln(N + 1) / (n_k + 1))`` for skills this agent has
  chosen rarely (``N`` selections in all, ``n_k`` of this skill), so a new skill is tried at
  least a few times before the ranking freezes on the old favourites.

The confidence is ``w_rel * relevance + w_app * (applicability + 1) / 2 + w_pass * pass_rate +
w_explore * exploration``. BM25 is :mod:`bm25s` (``k1 = 1.5``, ``b = 0.75``), with the variant
this module always used: Lucene's idf ``log(1 + (N - df + 0.5) / (df + 0.5))``, which stays
positive, times ATIRE's term weight ``f (k1 + 1) / (f + k1 (1 - b + b |d| / avgdl))``
(``method="atire", idf_method="lucene"``), in float64. bm25s's default, Lucene's term weight,
drops the ``k1 + 1`` factor: the ranking would be the same but every recorded ``bm25`` value
would shrink by 2.5, so the older numbers stay comparable this way.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from cosplay_agents.decision.conditions import Predicates, literal_status
from cosplay_agents.skills.bank import Skill

__all__ = [
    "BM25",
    "Candidate",
    "RetrievalWeights",
    "Retriever",
    "applicability",
    "skill_document",
    "tokenize",
]

_TOKEN = re.compile(r"[a-z0-9]+")
_LITERAL_SHAPE = re.compile(r"^(?:not\s+|!)?[A-Za-z_][\w.]*(?:\s*(?:<=|>=|!=|==|=|<|>)\s*\S+)?$")


def tokenize(text: str) -> list[str]:
    """Lower-case alphanumeric tokens; ``max_tile_in_corner`` gives four tokens."""
    return _TOKEN.findall(text.lower())


class BM25:
    """Okapi BM25 over a fixed list of token lists (:mod:`bm25s`, see the module docstring)."""

    def __init__(self, documents: Sequence[Sequence[str]], k1: float = 1.5, b: float = 0.75):
        self.k1, self.b = k1, b
        self.size = len(documents)
        self._index: Any = None
        if any(documents):  # bm25s cannot index an empty corpus; nothing then matches anyway
            import bm25s  # about a second (it imports jax where installed): only agents pay

            self._index = bm25s.BM25(
                k1=k1, b=b, method="atire", idf_method="lucene", dtype="float64"
            )
            self._index.index([list(doc) for doc in documents], show_progress=False)

    def scores(self, query: Iterable[str]) -> list[float]:
        """BM25 of ``query`` against every document, in document order.

        A repeated query term counts once per occurrence; a term no document has adds 0.
        """
        terms = list(query)
        if self._index is None or not terms:
            return [0.0] * self.size
        ids = self._index.get_tokens_ids(terms)  # unknown terms dropped, repeats kept
        return [float(v) for v in self._index.get_scores_from_ids(ids)]


def skill_document(skill: Skill) -> list[str]:
    """The tokens BM25 indexes for ``skill``: its name, category, protocol and contract."""
    proto = skill.protocol
    parts = [
        skill.name,
        skill.category,
        proto.summary,
        *proto.preconditions,
        *proto.plan,
        *proto.success_criteria,
        *proto.abort_criteria,
        *skill.contract.add,
        *skill.contract.delete,
    ]
    return tokenize(" ".join(parts))


def applicability(skill: Skill, predicates: Predicates) -> float:
    """How well ``skill`` fits ``predicates``, in ``[-1, 1]`` (0: nothing checkable).

    Each checkable clause scores +1 when it fits, -1 when it contradicts the state, -0.5 when
    its predicate is missing (the reference code's effects-compatibility score):

    * a precondition fits when it holds now;
    * an *added* literal fits when it does not hold yet (there is something to achieve);
    * a *deleted* literal fits when it holds now (there is something to remove).

    Prose preconditions and trend literals (``key:up``) carry no symbolic claim about the
    current state and are left out rather than guessed.
    """
    scores: list[float] = []
    for cond in skill.protocol.preconditions:
        status = literal_status(cond, predicates)
        if status is None:
            if _LITERAL_SHAPE.match(cond.strip()):
                scores.append(-0.5)  # a symbolic claim whose predicate is missing now
            continue
        scores.append(1.0 if status else -1.0)
    for lit, want in [(a, False) for a in skill.contract.add] + [
        (d, True) for d in skill.contract.delete
    ]:
        if lit.endswith((":up", ":down")):
            continue
        status = literal_status(lit, predicates)
        if status is None:
            scores.append(-0.5)
        else:
            scores.append(1.0 if status == want else -1.0)
    return sum(scores) / len(scores) if scores else 0.0


@dataclass(frozen=True)
class RetrievalWeights:
    """Weights of the retrieval confidence (the reference code's defaults)."""

    relevance: float = 0.40
    applicability: float = 0.30
    pass_rate: float = 0.30
    exploration: float = 0.15


@dataclass(frozen=True)
class Candidate:
    """One ranked skill, with every term of its confidence (recorded for training)."""

    skill: Skill
    confidence: float
    relevance: float
    applicability: float
    exploration: float
    bm25: float

    def as_dict(self) -> dict[str, float | str]:
        """JSON-ready form for the step record."""
        return {
            "skill": self.skill.skill_id,
            "name": self.skill.name,
            "confidence": round(self.confidence, 6),
            "relevance": round(self.relevance, 6),
            "applicability": round(self.applicability, 6),
            "exploration": round(self.exploration, 6),
            "bm25": round(self.bm25, 6),
        }


class Retriever:
    """Ranks a bank's active skills for a query; remembers how often each was chosen.

    Args:
        skills: the skills to rank (the bank's active skills).
        weights: confidence weights.
        top_k: how many candidates :meth:`rank` returns.
    """

    def __init__(
        self,
        skills: Sequence[Skill],
        weights: RetrievalWeights = RetrievalWeights(),  # noqa: B008 (frozen)
        top_k: int = 3,
    ) -> None:
        if top_k < 1:
            raise ValueError(f"top_k must be >= 1, got {top_k}")
        self.skills = list(skills)
        self.weights = weights
        self.top_k = top_k
        self.index = BM25([skill_document(s) for s in self.skills])
        self.uses: Counter[str] = Counter()

    @property
    def total_uses(self) -> int:
        """Selections so far (``N`` of the exploration bonus)."""
        return sum(self.uses.values())

    def note_selected(self, skill_id: str) -> None:
        """Count one selection of ``skill_id`` (lowers its exploration bonus)."""
        self.uses[skill_id] += 1

    def exploration(self, skill_id: str) -> float:
        """UCB bonus of one skill."""
        return math.sqrt(math.log(self.total_uses + 1) / (self.uses[skill_id] + 1))

    def rank(self, query: str, predicates: Mapping[str, bool | int | str]) -> list[Candidate]:
        """The ``top_k`` skills by confidence, best first (ties by skill id, so deterministic)."""
        if not self.skills:
            return []
        raw = self.index.scores(tokenize(query))
        best = max(raw)
        w = self.weights
        out = []
        for skill, bm in zip(self.skills, raw, strict=True):
            rel = bm / best if best > 0 else 0.0
            app = applicability(skill, predicates)
            exp = self.exploration(skill.skill_id)
            conf = (
                w.relevance * rel
                + w.applicability * (app + 1) / 2
                + w.pass_rate * skill.contract.pass_rate
                + w.exploration * exp
            )
            out.append(Candidate(skill, conf, rel, app, exp, bm))
        out.sort(key=lambda c: (-c.confidence, c.skill.skill_id))
        return out[: self.top_k]
