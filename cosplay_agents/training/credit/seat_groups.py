"""Same-prompt GRPO groups for multi-player games (Avalon, Diplomacy), one seat's decision each.

The single-player groups (:mod:`cosplay_agents.training.credit.groups`) score a sampled move by the
reward of its own step. In Avalon and Diplomacy a decision rarely pays at once: Avalon pays
the winning side at the end of the game; Diplomacy pays each power its supply-centre share
(centres / 18) when a phase is adjudicated, after every power has ordered. So each member of
a group is played from the restored state of its decision and the game is *continued* by the
scripted bots in every seat (a rollout policy, as in Monte Carlo tree search) for up to
``lookahead`` decisions (Avalon: to the end of the game; Diplomacy: a few phases); its reward
is what the deciding seat earns over that continuation (the env's Appendix D reward: the win
for Avalon, the supply-centre share for Diplomacy) plus the skill-following shaping of the
step itself. The bots are rebuilt with the same seeds for every member (common random
numbers), so members differ only by their own action.

The harness loop's snapshots (:class:`AECSnapshotRecorder`) line up with its decisions: the
``t``-th decision of the episode (whatever the seat) was chosen in ``snapshots[t]``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from cosplay_agents.baselines import make_baseline
from cosplay_agents.core.records import DecisionRecord
from cosplay_agents.core.seeding import derive_seed
from cosplay_agents.decision.actions import reply_action
from cosplay_agents.training.credit.groups import GroupReport
from cosplay_agents.training.credit.reward_parts import satisfied_effects
from cosplay_agents.training.credit.rewards import ActionTakingWeights, action_taking_reward
from cosplay_agents.training.optim.grpo import GRPOTrainer, Sample
from cosplay_agents.training.rollout.chat import prompt_ids
from cosplay_envs.core import restore_env, snapshot_env

__all__ = ["AECSnapshotRecorder", "SeatGroupConfig", "continuation_reward", "seat_groups"]


class AECSnapshotRecorder:
    """An AEC env that keeps its full state before every decision (a live seat's step).

    Everything else is the wrapped env's own (attribute access is forwarded), so the harness
    loop plays it unchanged; a dead seat's ``step(None)`` is not a decision and is not kept.
    """

    def __init__(self, env: Any) -> None:
        self.env = env
        self.snapshots: list[Any] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self.env, name)

    def reset(self, *args: Any, **kwargs: Any) -> Any:
        """Reset and forget the previous episode's states."""
        self.snapshots = []
        return self.env.reset(*args, **kwargs)

    def step(self, action: Any) -> None:
        """Record the state (a live seat's decision), then step."""
        seat = self.env.agent_selection
        if not (self.env.terminations.get(seat) or self.env.truncations.get(seat)):
            self.snapshots.append(snapshot_env(self.env))
        self.env.step(action)

    def close(self) -> None:
        """Close the wrapped env."""
        self.env.close()


@dataclass(frozen=True)
class SeatGroupConfig:
    """How multi-player decision states become GRPO groups.

    Attributes:
        states: decision states per update that get a group (drawn without replacement).
        lookahead: decisions (any seat's) the scripted continuation plays after the action.
    """

    states: int = 16
    lookahead: int = 200

    def __post_init__(self) -> None:
        if self.states < 1 or self.lookahead < 0:
            raise ValueError("SeatGroupConfig needs states >= 1 and lookahead >= 0")


def continuation_reward(
    env: Any, game: str, seat: str, action: Any, lookahead: int, seed: int
) -> tuple[float, dict[str, Any]]:
    """What ``seat`` earns from playing ``action`` now, then ``lookahead`` bot decisions.

    ``env`` is in the decision's state with ``seat`` to act. Returns the seat's summed reward
    and its predicates right after the action (for the skill shaping).
    """
    env.step(action)
    total = float(env.rewards.get(seat, 0.0))
    after = dict(env.infos.get(seat, {}).get("predicates") or {})
    bots: dict[str, Any] = {}
    for _ in range(lookahead):
        if not env.agents:
            break
        current = env.agent_selection
        observation, _, terminated, truncated, info = env.last()
        if terminated or truncated:
            env.step(None)
            continue
        if current not in bots:
            bots[current] = make_baseline("scripted", game, derive_seed(seed, current))
        env.step(bots[current].act(observation, info))
        total += float(env.rewards.get(seat, 0.0))
    return total, after


def _skill_start(steps: Sequence[Any], t: int, seat: str) -> Mapping[str, Any]:
    """The predicates where ``seat``'s skill active at step ``t`` became active."""
    record = DecisionRecord.from_extras(steps[t].extras)
    skill = record.skill if record is not None else ""
    start = steps[t].predicates
    for step in reversed(steps[:t]):
        if step.agent != seat:
            continue
        earlier = DecisionRecord.from_extras(step.extras)
        if earlier is None or earlier.skill != skill or not skill:
            break
        start = step.predicates
    return start


def seat_groups(
    trainer: GRPOTrainer,
    adapter: str,
    game: str,
    episodes: Sequence[Any],
    env: Any,
    contracts: Mapping[str, frozenset[str]],
    config: SeatGroupConfig,
    *,
    seed: int,
    weights: ActionTakingWeights = ActionTakingWeights(),  # noqa: B008 (frozen)
) -> tuple[list[Sample], GroupReport]:
    """GRPO samples of ``adapter``: ``G`` completions at each of ``config.states`` decisions.

    ``episodes`` are :class:`~cosplay_agents.training.rollout.episodes.Episode` objects played on an
    :class:`AECSnapshotRecorder`; only their ``trained`` seats' decisions are candidates (in
    self-play, every seat's). ``env`` is a reset env of the same game and settings.
    """
    candidates = [
        (e, t)
        for e, ep in enumerate(episodes)
        for t, step in enumerate(ep.result.steps)
        if t < len(ep.snapshots)
        and step.agent in ep.trained
        and (record := DecisionRecord.from_extras(step.extras)) is not None
        and record.prompt
    ]
    picks = np.random.default_rng(seed).permutation(len(candidates))[: config.states]
    tokenizer = trainer.model.tokenizer
    samples: list[Sample] = []
    report = GroupReport()
    for i in sorted(int(p) for p in picks):
        e, t = candidates[i]
        episode = episodes[e]
        step = episode.result.steps[t]
        record = DecisionRecord.from_extras(step.extras)
        assert record is not None  # filtered above
        key = f"state-{episode.seed}-{t}-{step.agent}"
        group = trainer.sample(adapter, prompt_ids(tokenizer, record.prompt, 0), group=key)
        contract = contracts.get(record.skill, frozenset()) if record.skill else frozenset()
        start = _skill_start(episode.result.steps, t, step.agent)
        before = satisfied_effects(contract, start, step.predicates)
        rewards: list[float | None] = []
        for sample in group:
            restore_env(env, episode.snapshots[t])
            if env.agent_selection != step.agent:  # snapshots must line up with decisions
                raise RuntimeError(
                    f"snapshot {t} of episode {episode.seed} is {env.agent_selection}'s turn, "
                    f"but the recorded decision is {step.agent}'s: record the episode with "
                    "AECSnapshotRecorder"
                )
            observation, _, _, _, info = env.last()
            text = tokenizer.decode(sample.completion_ids, skip_special_tokens=True)
            action = reply_action(text, observation, info, list(record.options), record.prompt)
            if action is None:
                rewards.append(None)
                report.unusable += 1
                continue
            earned, after = continuation_reward(
                env, game, step.agent, action, config.lookahead, derive_seed(seed, key)
            )
            now = satisfied_effects(contract, start, after)
            rewards.append(action_taking_reward(earned, contract, before, now,
                                                weights=weights).total)  # fmt: skip
        samples += report.credit(group, rewards)
    return samples, report
