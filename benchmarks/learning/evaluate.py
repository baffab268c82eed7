"""The learning benchmark's states and scoring (``__main__`` runs the conditions through them).

Kept apart from the conditions so that what is measured (which states, how a decision is
scored, how a whole episode is scored) reads on its own: every condition goes through these
same functions, on the same states and seeds, so its numbers are paired with the others'.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

import cosplay_envs  # noqa: F401  (registers the ids)
from cosplay_agents.baselines import make_baseline
from cosplay_agents.baselines.twenty48 import ExpectimaxPolicy
from cosplay_agents.core.adapters import AdapterMap
from cosplay_agents.core.records import DecisionRecord
from cosplay_agents.core.seeding import derive_seed
from cosplay_agents.decision.agent import SkillAgent
from cosplay_agents.harness.report.stats import t_ci
from cosplay_agents.training.rollout.agent import TRAINING_HISTORY
from cosplay_agents.training.rollout.chat import TrainerChatBackend
from cosplay_agents.training.rollout.episodes import TeacherAgent, TeacherBackend, play_episodes
from cosplay_envs.core import restore_env, snapshot_env

#: Only the action adapter is trained here; every other function would ask the base model.
ADAPTERS = AdapterMap.from_mapping(
    dict.fromkeys(("retrieval", "segmentation", "contract", "curator"))
)
TRAIN_SEEDS, EVAL_SEEDS = 0, 50_000  # disjoint seed ranges: episodes never cross


@dataclass(frozen=True)
class State:
    """One decision state: where it came from, the env state, what the agent sees, and the
    teacher's normalised value of each legal move."""

    key: str
    snapshot: Any
    observation: Any
    info: dict[str, Any]
    values: dict[int, float]


def normalised_values(observation: Any) -> dict[int, float]:
    """Expectimax value of each legal move, scaled to [0, 1] over the legal moves."""
    board = tuple(int(e) for e in np.asarray(observation["observation"]).reshape(-1))
    raw = ExpectimaxPolicy().move_values(board)
    low, high = min(raw.values()), max(raw.values())
    return {a: (v - low) / (high - low) if high > low else 1.0 for a, v in raw.items()}


def collect(first_seed: int, count: int, every: int, horizon: int) -> list[State]:
    """``count`` states, every ``every``-th decision of seeded expectimax and random episodes."""
    env = gym.make("cosplay/2048-v0", max_episode_steps=horizon)
    states: list[State] = []
    seed = first_seed
    while len(states) < count:
        policy = make_baseline("scripted" if seed % 2 == 0 else "random", "2048", seed)
        obs, info = env.reset(seed=seed)
        for t in range(horizon):
            if t % every == every - 1 and len(states) < count:
                values = normalised_values(obs)
                states.append(State(f"{seed}-{t}", snapshot_env(env), obs, info, values))
            obs, _, terminated, truncated, info = env.step(policy.act(obs, info))
            if terminated or truncated:
                break
        seed += 1
    env.close()
    return states


def merge_score(env: gym.Env, state: State, action: int) -> float:
    """The merge score of playing ``action`` in ``state``."""
    restore_env(env, state.snapshot)
    return float(env.step(action)[1])


def teacher_records(states: list[State]) -> list[DecisionRecord]:
    """The agent's prompt for each state, answered in its format by the expectimax teacher."""
    out = []
    for state in states:
        agent = SkillAgent(
            TeacherBackend(ADAPTERS),
            "2048",
            skills="none",
            use_adapters=True,
            adapters=ADAPTERS,
            history=0,
            name="teacher",
        )
        teacher = TeacherAgent(make_baseline("scripted", "2048", 0), agent)
        teacher.act(state.observation, state.info)
        out.append(agent.records[-1])
    return out


@dataclass(frozen=True)
class Condition:
    """What a condition plays with: the trainer (model + adapters), which adapters answer,
    and the skill bank the agent retrieves from (``None``: no skills, as SFT and GRPO train)."""

    trainer: Any
    use_adapters: bool
    adapters: AdapterMap = ADAPTERS
    bank: Any = None
    max_tokens: int | None = None  # its own reply budget (else the benchmark's)

    def agent(self, tokens: int, limit: int, seed: int, history: int) -> SkillAgent:
        """The decision agent of this condition, with the full agent prompt."""
        return SkillAgent(
            TrainerChatBackend(self.trainer, max_prompt_tokens=limit, greedy=True),
            "2048",
            bank=self.bank,
            skills="bank" if self.bank is not None else "none",
            use_adapters=self.use_adapters,
            adapters=self.adapters,
            max_tokens=self.max_tokens or tokens,
            history=history,
            seed=seed,
        )


def evaluate(
    condition: Condition,
    states: list[State],
    tokens: int,
    env: gym.Env,
    teacher: list[DecisionRecord],
    limit: int,
) -> dict[str, Any]:
    """One greedy-seeded decision per state: scores, fallbacks, truncations, agreement."""
    started = time.perf_counter()
    scores, merges, fallbacks, truncations, agree = [], [], [], 0, 0
    selections = skill_fallbacks = 0
    for state, taught in zip(states, teacher, strict=True):
        agent = condition.agent(tokens, limit, derive_seed("eval", state.key), history=0)
        action = int(agent.act(state.observation, state.info))
        record = agent.records[-1]
        scores.append(state.values.get(action, 0.0))
        merges.append(merge_score(env, state, action))
        fallbacks.append(bool(record.fallback))
        selections += bool(record.skill_parse)
        skill_fallbacks += record.skill_parse == "fallback"
        truncations += bool(record.truncation.get("truncated"))
        agree += record.action_text == taught.action_text
        if len(scores) % 50 == 0:
            print(f"  evaluated {len(scores)}/{len(states)} states", file=sys.stderr)
    n = len(states)
    return {
        "scores": scores,
        "merges": merges,
        "fallback_rate": sum(fallbacks) / n,
        "fallbacks": fallbacks,
        "skill_selections": selections,
        "skill_fallbacks": skill_fallbacks,
        "truncations": truncations,
        "agreement": agree / n,
        "seconds": time.perf_counter() - started,
    }


def evaluate_episodes(
    condition: Condition, seeds: list[int], horizon: int, tokens: int, limit: int
) -> dict[str, Any]:
    """Whole 2048 episodes (the harness loop) at ``horizon``: each seed's game score.

    The agent keeps its intention and training's history (``TRAINING_HISTORY`` steps);
    the fallback rate and truncations are over every decision of every episode.
    """
    started = time.perf_counter()
    episodes = play_episodes(
        "2048",
        lambda seed, k: condition.agent(
            tokens, limit, derive_seed("episode", seed), history=TRAINING_HISTORY
        ),
        seeds,
        horizon,
    )
    records = [r for e in episodes for r in e.policy.records]
    return {
        "returns": [e.trained_return() for e in episodes],
        "decisions": len(records),
        "fallback_rate": sum(r.fallback for r in records) / max(len(records), 1),
        "skill_selections": sum(bool(r.skill_parse) for r in records),
        "skill_fallbacks": sum(r.skill_parse == "fallback" for r in records),
        "truncations": sum(bool(r.truncation.get("truncated")) for r in records),
        "seconds": time.perf_counter() - started,
    }


def reference_rows(
    held_out: list[State],
    taught: list[Any],
    env: gym.Env,
    results: dict[str, Any],
    imitation: BoardImitation | None = None,
) -> None:
    """Rule and learner references on the same states, beside the conditions.

    * random: a uniformly random legal move;
    * first legal move: the agent's own fallback rule, which plays every reply it can't use
      (a condition's score is partly this rule's, in proportion to its fallback rate);
    * board imitation: ``imitation``, a plain learner fitted to the teacher's moves on the
      training states (:class:`BoardImitation`): what imitation of the same examples that SFT
      gets reaches without a language model;
    * teacher: its own move (1 by construction).
    """

    def random_move(state: State) -> int:
        legal = np.flatnonzero(state.observation["action_mask"])
        return int(np.random.default_rng(derive_seed("random", state.key)).choice(legal))

    moves = {
        "random (reference)": [random_move(s) for s in held_out],
        "first legal move (reference)": [
            int(np.flatnonzero(s.observation["action_mask"])[0]) for s in held_out
        ],
    }
    if imitation is not None:
        moves["board imitation (reference)"] = imitation.moves(held_out)
    moves["teacher (reference)"] = teacher_moves(taught)
    for name, chosen in moves.items():
        results[name] = {
            "scores": [s.values.get(a, 0.0) for s, a in zip(held_out, chosen, strict=True)],
            "merges": [merge_score(env, s, a) for s, a in zip(held_out, chosen, strict=True)],
        }


@dataclass(frozen=True)
class BoardImitation:
    """Multinomial logistic regression from board features to the teacher's move.

    Fitted by full-batch gradient descent from zeros (deterministic, no library beyond numpy),
    with a small L2 penalty; it plays the legal move it scores highest.
    """

    weights: np.ndarray

    @staticmethod
    def features(state: State) -> np.ndarray:
        """Log2 tiles (scaled), empty cells, legal moves and a bias."""
        board = np.asarray(state.observation["observation"], dtype=float).reshape(-1)
        logs = np.log2(np.maximum(board, 1.0))
        mask = np.asarray(state.observation["action_mask"], dtype=float)
        return np.concatenate([logs / 11.0, logs == 0, mask, [1.0]])

    @classmethod
    def fit(
        cls,
        states: list[State],
        moves: list[int],
        steps: int = 3000,
        lr: float = 0.5,
        l2: float = 1e-3,
    ) -> BoardImitation:
        """Fit to ``moves`` (the teacher's, one per state)."""
        x = np.stack([cls.features(s) for s in states])
        y = np.zeros((len(states), 4))
        y[np.arange(len(states)), moves] = 1.0
        w = np.zeros((x.shape[1], 4))
        for _ in range(steps):
            logits = x @ w
            p = np.exp(logits - logits.max(axis=1, keepdims=True))
            p /= p.sum(axis=1, keepdims=True)
            w -= lr * (x.T @ (p - y) / len(states) + l2 * w)
        return cls(w)

    def moves(self, states: list[State]) -> list[int]:
        """The legal move with the highest score, in each state."""
        out = []
        for s in states:
            scores = self.features(s) @ self.weights
            legal = np.asarray(s.observation["action_mask"], dtype=bool)
            out.append(int(np.argmax(np.where(legal, scores, -np.inf))))
        return out


def teacher_moves(taught: list[DecisionRecord]) -> list[int]:
    """The env action of each teacher record's chosen option."""
    return [int(r.option_actions[r.options.index(r.action_text)]) for r in taught]


def t_interval(values: list[float]) -> tuple[float, float]:
    """Mean and the half-width of its 95% Student-t interval (the harness's own)."""
    summary = t_ci(values)
    return summary.mean, summary.half_width
