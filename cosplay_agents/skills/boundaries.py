"""Stage 1 of the skill-bank agent: propose candidate skill boundaries.

Every step ``t >= 1`` gets a score from cheap local signals that a new skill may start there
(COS-PLAY section 4.2, "Boundary Proposal"):

* **predicate flips** between the state before step ``t - 1`` and the state before step ``t``
  (what the previous action changed), over keys that do not *flicker* (a key that changes on
  more than ``flicker_rate`` of the transitions carries no boundary information: 2048's score);
* **intention-tag changes** between the two steps (``extras["intention"]``);
* **reward spikes**: ``|r_{t-1} - mean| >= reward_z * std`` over the sequence;
* **surprisal peaks** (optional ``extras["surprisal"]``, e.g. an LLM's token surprisal);
* **switches between skill selection and primitive actions**: ``extras["skill"]`` changes
  (including to or from no skill).

Scores are weighted sums clipped to 1. Candidates whose score reaches ``threshold`` are kept,
then non-maximum suppression within ``merge_radius`` steps removes redundant neighbours. The
defaults aim at *recall*: segmentation (stage 2) decides which candidates become boundaries,
so a missed boundary here is unrecoverable while a spurious one only costs decoding time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosplay_agents.skills.effects import SeatSequence, intention_tag

__all__ = ["BoundaryConfig", "Candidate", "flicker_keys", "propose_boundaries"]


@dataclass(frozen=True)
class BoundaryConfig:
    """Weights and thresholds of boundary proposal.

    Attributes:
        w_flip: weight of predicate flips (saturates at ``flip_saturation`` flipped keys). The
            largest weight, because a changed fact is the most direct evidence that one piece of
            behaviour finished.
        flip_saturation: flipped keys that count as full evidence (1: flickering keys are
            already excluded, so one flip of a stable key is a real event; with 2, games whose
            stable predicates change one at a time, like Candy Crush, got almost no cuts).
        w_intention: weight of an intention-tag change; the agent saying its subgoal changed.
        w_reward: weight of a reward spike; rewards often mark a completed subgoal.
        reward_z: z-score that counts as a spike (2: the usual outlier bar).
        w_surprisal: weight of a surprisal peak (optional signal, so kept small).
        surprisal_z: z-score that counts as a surprisal peak.
        w_switch: weight of a skill / primitive-action switch recorded by the decision agent.
        flicker_rate: keys changing on more than this fraction of transitions are ignored (the
            reference implementation's 0.4).
        threshold: minimum score of a candidate; low (0.2) for high recall: any single
            signal (a lone reward spike scores 0.25) is enough.
        merge_radius: candidates within this many steps of a stronger one are dropped (1:
            boundaries one step apart are the same event seen twice).
    """

    w_flip: float = 0.5
    flip_saturation: int = 1
    w_intention: float = 0.4
    w_reward: float = 0.25
    reward_z: float = 2.0
    w_surprisal: float = 0.2
    surprisal_z: float = 2.0
    w_switch: float = 0.4
    flicker_rate: float = 0.4
    threshold: float = 0.2
    merge_radius: int = 1


@dataclass(frozen=True)
class Candidate:
    """A proposed boundary: a skill may start at step ``t``.

    Attributes:
        t: step index (1 <= t < len(sequence)).
        score: boundary score in [0, 1].
        signals: names of the signals that fired (``"flip:key"``, ``"intention"``, ...).
    """

    t: int
    score: float
    signals: tuple[str, ...]


def flicker_keys(seq: SeatSequence, rate: float) -> frozenset[str]:
    """Keys whose value changes on more than ``rate`` of the sequence's transitions."""
    n = len(seq.states) - 1
    if n <= 0:
        return frozenset()
    changes: dict[str, int] = {}
    for a, b in zip(seq.states, seq.states[1:], strict=False):
        for key in a.keys() | b.keys():
            if a.get(key) != b.get(key):
                changes[key] = changes.get(key, 0) + 1
    return frozenset(k for k, c in changes.items() if c > rate * n)


def _zscores(values: np.ndarray) -> np.ndarray:
    std = float(values.std())
    if values.size == 0 or std < 1e-12:
        return np.zeros_like(values)
    return (values - values.mean()) / std


def _surprisal(seq: SeatSequence) -> np.ndarray | None:
    raw = [s.extras.get("surprisal") if s.extras else None for s in seq.steps]
    if all(v is None for v in raw):
        return None
    return np.array([float(v) if v is not None else 0.0 for v in raw])


def propose_boundaries(
    seq: SeatSequence, config: BoundaryConfig | None = None
) -> tuple[list[Candidate], frozenset[str]]:
    """Score every step of ``seq`` and return the kept candidates and the flickering keys.

    Deterministic: ties in suppression go to the earlier step.
    """
    cfg = config or BoundaryConfig()
    n = len(seq)
    flicker = flicker_keys(seq, cfg.flicker_rate)
    rewards_z = _zscores(np.array([s.reward for s in seq.steps], dtype=float))
    surprisal = _surprisal(seq)
    surprisal_z = _zscores(surprisal) if surprisal is not None else None
    tags = [intention_tag(s) for s in seq.steps]
    skills = [str(s.extras.get("skill") or "") if s.extras else "" for s in seq.steps]
    scored: list[Candidate] = []
    for t in range(1, n):
        a, b = seq.states[t - 1], seq.states[t]
        flipped = sorted(
            k for k in a.keys() | b.keys() if k not in flicker and a.get(k) != b.get(k)
        )
        signals = [f"flip:{k}" for k in flipped]
        score = cfg.w_flip * min(1.0, len(flipped) / max(1, cfg.flip_saturation))
        if tags[t] != tags[t - 1]:
            score += cfg.w_intention
            signals.append("intention")
        if abs(rewards_z[t - 1]) >= cfg.reward_z:
            score += cfg.w_reward
            signals.append("reward")
        if surprisal_z is not None and surprisal_z[t] >= cfg.surprisal_z:
            score += cfg.w_surprisal
            signals.append("surprisal")
        if skills[t] != skills[t - 1]:
            score += cfg.w_switch
            signals.append("switch")
        if score >= cfg.threshold:
            scored.append(Candidate(t, round(min(1.0, score), 6), tuple(signals)))
    return _suppress(scored, cfg.merge_radius), flicker


def _suppress(cands: list[Candidate], radius: int) -> list[Candidate]:
    """Non-maximum suppression: keep a candidate unless a stronger one lies within ``radius``."""
    if radius <= 0:
        return cands
    kept: list[Candidate] = []
    taken: set[int] = set()
    for cand in sorted(cands, key=lambda c: (-c.score, c.t)):
        if any(abs(cand.t - t) <= radius for t in taken):
            continue
        taken.add(cand.t)
        kept.append(cand)
    return sorted(kept, key=lambda c: c.t)
