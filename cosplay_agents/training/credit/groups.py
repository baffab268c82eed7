"""Same-prompt GRPO groups with per-decision credit, built from recorded rollouts.

GRPO compares completions of *one* prompt. An episode's decisions are all different prompts,
so crediting every decision with its episode's return (as the first version did) gives the
~90% of decisions that never mattered the same +-1 as the one that did. Here each group is a
single decision state:

1. The rollout env is wrapped in :class:`SnapshotRecorder`, which keeps the env's state before
   every step (``cosplay_envs.core.snapshot_env``: RNG and step counters included).
2. For a chosen decision, its recorded prompt (the exact messages the agent sent, from its
   :class:`~cosplay_agents.core.records.DecisionRecord`) is sampled ``G`` times with the
   current adapter.
3. Each completion is parsed exactly as the agent parses a reply (against the record's
   numbered options) and played from the restored state: its reward is that step's Appendix D
   action-taking reward (env reward, contract-following shaping, no switch cost since the
   skill is the same for the whole group) plus a short discounted lookahead under a seeded
   random policy that is the same for every completion of the group (common random numbers,
   so the lookahead adds no noise between members).
4. A completion that does not parse gets a format penalty: one spread below the group's worst
   usable reward, so it is pushed down without deciding how the usable ones compare.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from cosplay_agents.core.policy import legal_action_ids
from cosplay_agents.core.records import DecisionRecord
from cosplay_agents.core.seeding import derive_seed
from cosplay_agents.core.trajectory import Step
from cosplay_agents.decision.parsing import parse_choice
from cosplay_agents.training.credit.reward_parts import satisfied_effects
from cosplay_agents.training.credit.rewards import ActionTakingWeights, action_taking_reward
from cosplay_agents.training.optim.grpo import GRPOTrainer, Sample
from cosplay_agents.training.rollout.chat import prompt_ids
from cosplay_envs.core import restore_env, snapshot_env

__all__ = ["GroupConfig", "GroupReport", "SnapshotRecorder", "format_penalised", "state_groups"]


class SnapshotRecorder(gym.Wrapper):
    """Keeps the env's full state before every step, so any decision can be replayed.

    ``snapshots[t]`` is the state in which the ``t``-th action was chosen (the harness steps
    once per decision in single-player games, so it lines up with the trajectory's steps).
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.snapshots: list[Any] = []

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """Reset and forget the previous episode's states."""
        self.snapshots = []
        return self.env.reset(**kwargs)

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        """Record the state, then step."""
        self.snapshots.append(snapshot_env(self.env))
        return self.env.step(action)


@dataclass(frozen=True)
class GroupConfig:
    """How decision states become GRPO groups.

    Attributes:
        states: decision states per update that get a group (drawn without replacement).
        lookahead: env steps played after the completion's action by a seeded random legal
            policy, shared by the whole group (0: the step's own reward only).
        discount: weight of lookahead step ``j`` is ``discount ** j``.
    """

    states: int = 16
    lookahead: int = 2
    discount: float = 0.9

    def __post_init__(self) -> None:
        if self.states < 1 or self.lookahead < 0 or not 0 <= self.discount <= 1:
            raise ValueError("GroupConfig needs states >= 1, lookahead >= 0, 0 <= discount <= 1")


@dataclass
class GroupReport:
    """What one round of group building did (JSON-safe, for the run's metrics)."""

    groups: int = 0
    samples: int = 0
    unusable: int = 0
    reward_mean: float = 0.0

    def credit(self, group: Sequence[Sample], rewards: Sequence[float | None]) -> list[Sample]:
        """Give each member of one group its reward and count the group; returns the members.

        ``None`` marks an unusable reply; it gets the format penalty (:func:`format_penalised`).
        """
        penalised = format_penalised(rewards)
        total = self.reward_mean * self.samples + sum(penalised)
        for sample, reward in zip(group, penalised, strict=True):
            sample.reward = reward
        self.groups += 1
        self.samples += len(group)
        self.reward_mean = total / self.samples if self.samples else 0.0
        return list(group)

    def as_dict(self) -> dict[str, Any]:
        """JSON form; ``unusable_rate`` is the share of sampled replies that did not parse."""
        out = asdict(self)
        out["unusable_rate"] = self.unusable / self.samples if self.samples else 0.0
        return out


@dataclass(frozen=True)
class RecordedEpisode:
    """A played episode's steps and the env state before each of them."""

    seed: int
    steps: Sequence[Step]
    snapshots: Sequence[Any]


def format_penalised(rewards: Sequence[float | None]) -> list[float]:
    """Rewards with each unusable reply (``None``) set one spread below the worst usable one.

    The spread is the usable rewards' standard deviation, at least 1, so a group whose usable
    replies tie still ranks them above the unusable ones. With no usable reply every member
    gets 0: the group has no spread and teaches nothing (SFT's job is the format).
    """
    usable = [r for r in rewards if r is not None]
    if not usable:
        return [0.0] * len(rewards)
    floor = min(usable) - max(1.0, float(np.std(usable)))
    return [floor if r is None else float(r) for r in rewards]


def _skill_starts(steps: Sequence[Step]) -> list[Mapping[str, Any]]:
    """Per step, the predicates where its active skill became active (its shaping start)."""
    starts: list[Mapping[str, Any]] = []
    active, start = None, None
    for step in steps:
        record = DecisionRecord.from_extras(step.extras)
        skill = record.skill if record is not None and record.skill else None
        if skill != active:
            active, start = skill, step.predicates
        starts.append(start or step.predicates)
    return starts


def _play_out(env: gym.Env, obs: Any, seed: int, steps: int, discount: float) -> float:
    """Discounted env reward of ``steps`` random legal moves from ``obs`` (seeded)."""
    rng = np.random.default_rng(seed)
    total = 0.0
    for j in range(1, steps + 1):
        action = int(rng.choice(legal_action_ids(obs)))
        obs, reward, terminated, truncated, _ = env.step(action)
        total += discount**j * float(reward)
        if terminated or truncated:
            break
    return total


def _score(
    env: gym.Env,
    snapshot: Any,
    action: Any,
    step: Step,
    start: Mapping[str, Any],
    contract: frozenset[str],
    config: GroupConfig,
    seed: int,
    weights: ActionTakingWeights,
) -> float:
    """The Appendix D reward of playing ``action`` in ``snapshot``'s state, plus lookahead."""
    restore_env(env, snapshot)
    obs, reward, terminated, truncated, info = env.step(action)
    after = dict(info.get("predicates") or {})
    before = satisfied_effects(contract, start, step.predicates)
    now = satisfied_effects(contract, start, after)
    total = action_taking_reward(float(reward), contract, before, now, weights=weights).total
    if config.lookahead and not (terminated or truncated):
        total += _play_out(env, obs, seed, config.lookahead, config.discount)
    return total


def state_groups(
    trainer: GRPOTrainer,
    adapter: str,
    episodes: Sequence[RecordedEpisode],
    env: gym.Env,
    contracts: Mapping[str, frozenset[str]],
    config: GroupConfig,
    *,
    seed: int,
    weights: ActionTakingWeights = ActionTakingWeights(),  # noqa: B008 (frozen)
    outcome: Callable[[RecordedEpisode, int, Any], float] | None = None,
) -> tuple[list[Sample], GroupReport]:
    """GRPO samples of ``adapter``: ``G`` completions at each of ``config.states`` decisions.

    ``env`` is a reset env of the same game and settings the episodes were played with; it is
    restored to each decision's snapshot (and left in some later state). Decisions are drawn
    from those whose record has numbered options, with a generator seeded by ``seed``.
    ``outcome(episode, t, action)``, when given, replaces the played reward (the Appendix D
    step reward plus lookahead) as a completion's reward, e.g. a teacher's value of the move.
    """
    candidates = [
        (e, t)
        for e, ep in enumerate(episodes)
        for t, step in enumerate(ep.steps)
        if t < len(ep.snapshots)
        and (record := DecisionRecord.from_extras(step.extras)) is not None
        and record.options
        and record.prompt
    ]
    rng = np.random.default_rng(seed)
    picks = rng.permutation(len(candidates))[: config.states]
    tokenizer = trainer.model.tokenizer
    samples: list[Sample] = []
    report = GroupReport()
    starts = {e: _skill_starts(ep.steps) for e, ep in enumerate(episodes)}
    for i in sorted(int(p) for p in picks):
        e, t = candidates[i]
        episode, step = episodes[e], episodes[e].steps[t]
        record = DecisionRecord.from_extras(step.extras)
        assert record is not None  # filtered above
        key = f"state-{episode.seed}-{t}"
        group = trainer.sample(adapter, prompt_ids(tokenizer, record.prompt, 0), group=key)
        lookahead_seed = derive_seed(seed, key)
        contract = contracts.get(record.skill, frozenset()) if record.skill else frozenset()
        rewards: list[float | None] = []
        for sample in group:
            text = tokenizer.decode(sample.completion_ids, skip_special_tokens=True)
            parsed = parse_choice(text, record.options, prompt=record.prompt)
            if not parsed.ok:
                rewards.append(None)
                report.unusable += 1
                continue
            action = record.option_actions[int(parsed.index)]  # type: ignore[arg-type]
            if outcome is not None:
                rewards.append(float(outcome(episode, t, action)))
                continue
            rewards.append(
                _score(env, episode.snapshots[t], action, step, starts[e][t], contract,
                       config, lookahead_seed, weights)
            )  # fmt: skip
        samples += report.credit(group, rewards)
    return samples, report
