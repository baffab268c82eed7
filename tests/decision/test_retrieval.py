"""Retrieval ranking on a crafted bank: BM25, applicability, exploration."""

from __future__ import annotations

import math

import pytest

from benchmarks.skill_banks import skill, tetris_bank
from cosplay_agents.decision.retrieval import (
    BM25,
    RetrievalWeights,
    Retriever,
    applicability,
    tokenize,
)


def test_tokenize_splits_identifiers() -> None:
    assert tokenize("max_tile_in_corner=yes, Rot1") == [
        "max",
        "tile",
        "in",
        "corner",
        "yes",
        "rot1",
    ]


def test_bm25_matches_hand_computation() -> None:
    docs = [["a", "b"], ["b", "c", "c"], ["d"]]
    bm = BM25(docs, k1=1.5, b=0.75)
    avgdl = 2.0
    idf_c = math.log((3 - 1 + 0.5) / (1 + 0.5) + 1)
    norm = 1.5 * (1 - 0.75 + 0.75 * 3 / avgdl)
    expected = idf_c * 2 * 2.5 / (2 + norm)
    scores = bm.scores(["c"])
    assert scores[0] == 0.0 and scores[2] == 0.0
    assert scores[1] == pytest.approx(expected)
    # A term in more documents is worth less.
    assert bm.scores(["b"])[0] < bm.scores(["a"])[0]


def test_bm25s_keeps_the_lucene_idf_and_atire_term_weight() -> None:
    # Two terms, one repeated, one no document has; an empty document in the corpus.
    docs = [["a", "b", "b"], ["b"], []]
    bm = BM25(docs, k1=1.2, b=0.5)
    avgdl = 4 / 3

    def weight(f: int, length: int) -> float:  # ATIRE: f (k1 + 1) / (f + k1 (1 - b + b L/avgdl))
        return f * 2.2 / (f + 1.2 * (0.5 + 0.5 * length / avgdl))

    idf_a, idf_b = (math.log(1 + (3 - df + 0.5) / (df + 0.5)) for df in (1, 2))  # Lucene
    scores = bm.scores(["a", "b", "zzz", "b"])
    assert scores[0] == pytest.approx(idf_a * weight(1, 3) + 2 * idf_b * weight(2, 3), rel=1e-12)
    assert scores[1] == pytest.approx(2 * idf_b * weight(1, 1), rel=1e-12)
    assert scores[2] == 0.0


def test_bm25_without_terms_or_documents_scores_zero() -> None:
    assert BM25([]).scores(["a"]) == []
    assert BM25([[], []]).scores(["a"]) == [0.0, 0.0]
    assert BM25([["a"], ["b"]]).scores([]) == [0.0, 0.0]
    assert BM25([["a"], ["b"]]).scores(["zzz"]) == [0.0, 0.0]


def test_relevance_ranks_the_matching_protocol_first() -> None:
    bank = tetris_bank()
    # Only text relevance counts here.
    r = Retriever(bank.active_skills(), RetrievalWeights(1.0, 0.0, 0.0, 0.0), top_k=3)
    ranked = r.rank("dig out the buried holes", {})
    assert [c.skill.skill_id for c in ranked][0] == "S0002"
    assert ranked[0].relevance == 1.0
    ranked = r.rank("keep a well open for a tetris", {})
    assert ranked[0].skill.skill_id == "S0003"


def test_applicability_scores_preconditions_and_contract() -> None:
    bank = tetris_bank()
    clear, dig, flat = (bank.skills[k] for k in ("S0001", "S0002", "S0003"))
    state = {"can_clear_line": True, "has_holes": False, "surface": "flat", "tetris_ready": False}
    # clear: pre holds (+1), delete can_clear_line holds (+1); the trend literal is skipped.
    assert applicability(clear, state) == 1.0
    # dig: pre has_holes false (-1), delete has_holes not holding (-1).
    assert applicability(dig, state) == -1.0
    # flat: surface=flat (+1), not has_holes (+1), add tetris_ready not yet (+1).
    assert applicability(flat, state) == 1.0
    # A missing predicate counts -0.5.
    assert applicability(dig, {}) == -0.5
    assert applicability(skill("S9", "x", "prose only", pre=("be careful",)), state) == 0.0


def test_applicability_decides_between_equal_texts() -> None:
    a = skill("S0001", "alpha", "same words here", pre=("ready",))
    b = skill("S0002", "beta", "same words here", pre=("not ready",))
    r = Retriever([a, b], RetrievalWeights(0.4, 0.3, 0.0, 0.0))
    assert r.rank("same words", {"ready": True})[0].skill.skill_id == "S0001"
    assert r.rank("same words", {"ready": False})[0].skill.skill_id == "S0002"


def test_exploration_bonus_favours_little_used_skills() -> None:
    a = skill("S0001", "alpha", "same words here")
    b = skill("S0002", "beta", "same words here")
    r = Retriever([a, b], RetrievalWeights(0.4, 0.3, 0.3, 0.15))
    assert r.rank("same", {})[0].skill.skill_id == "S0001"  # tie: broken by id
    for _ in range(3):
        r.note_selected("S0001")
    top = r.rank("same", {})[0]
    assert top.skill.skill_id == "S0002"
    assert top.exploration == pytest.approx(math.sqrt(math.log(4) / 1))
    assert r.exploration("S0001") == pytest.approx(math.sqrt(math.log(4) / 4))


def test_confidence_is_the_documented_sum() -> None:
    bank = tetris_bank()
    w = RetrievalWeights()
    r = Retriever(bank.active_skills(), w, top_k=1)
    state = {"can_clear_line": True}
    (c,) = r.rank("clear lines", state)
    expected = (
        w.relevance * c.relevance
        + w.applicability * (c.applicability + 1) / 2
        + w.pass_rate * c.skill.contract.pass_rate
        + w.exploration * c.exploration
    )
    assert c.confidence == pytest.approx(expected)
    assert c.as_dict()["skill"] == "S0001"


def test_top_k_and_validation() -> None:
    bank = tetris_bank()
    assert len(Retriever(bank.active_skills(), top_k=2).rank("x", {})) == 2
    assert Retriever([], top_k=2).rank("x", {}) == []
    with pytest.raises(ValueError, match="top_k"):
        Retriever(bank.active_skills(), top_k=0)
