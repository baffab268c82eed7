"""Rollouts with the real decision agent, and the rewards read from its records.

Training plays :class:`~cosplay_agents.decision.agent.SkillAgent` through the harness's one episode
loop (:func:`~cosplay_agents.harness.run.episode.play_gym`) with a
:class:`~cosplay_agents.training.rollout.chat.TrainerChatBackend`, so the prompts, parsing, skill
retrieval and switching trained on are exactly those the benchmark runs. Each decision's
``extras["calls"]`` holds the sampled tokens and log-probabilities of every model call
(``training``). :func:`episode_reward` is an episode's Appendix D action-taking return (env reward +
0.1 x contract shaping + switching cost), the run's headline training signal;
:func:`retrieval_reward_at` is the measured reward of one skill choice, over the steps that skill
stayed active. GRPO's groups are built from these records elsewhere, one prompt per group
(:mod:`~cosplay_agents.training.credit.groups`,
:mod:`~cosplay_agents.training.credit.selection_groups`).

Steps are read through the typed :class:`~cosplay_agents.core.records.DecisionRecord`, never
by string keys, so the agent and training cannot drift apart silently.

Cold start uses the same agent with a :class:`TeacherBackend`: a scripted baseline chooses the
action and the reply is written in the agent's own reply format, so SFT teaches the prompts and
replies GRPO then samples.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cosplay_agents.core.adapters import DECISION_FUNCTIONS, DEFAULT_ADAPTERS, AdapterMap
from cosplay_agents.core.chat import ChatResult, Usage, UsageMeter
from cosplay_agents.core.loops import run_owning_loop
from cosplay_agents.core.policy import legal_action_ids
from cosplay_agents.core.records import DecisionRecord
from cosplay_agents.core.seeding import derive_seed
from cosplay_agents.core.trajectory import Step, Trajectory, read_mcap
from cosplay_agents.decision.state import rule_intention
from cosplay_agents.harness.agents import make_agent
from cosplay_agents.harness.games import GAMES
from cosplay_agents.harness.run.episode import make_env, play_aec, play_gym
from cosplay_agents.training.credit.reward_parts import satisfied_effects
from cosplay_agents.training.credit.rewards import (
    ActionTakingWeights,
    action_taking_reward,
    skill_retrieval_reward,
)

__all__ = [
    "Episode",
    "TeacherAgent",
    "TeacherBackend",
    "episode_reward",
    "episode_trajectory",
    "play_episodes",
    "recorded_trajectories",
    "retrieval_reward_at",
    "rotating_seats",
    "teacher_answer",
]


@dataclass
class Episode:
    """One played episode: its policies, the harness result, its seed, and the env's states.

    ``policy`` is the single-player policy, or seat -> policy in a multi-player game;
    ``trained`` lists the seats played by the policy being trained (all of them in
    self-play). ``snapshots`` holds the env state before each decision when the env was
    wrapped in a snapshot recorder (else it is empty).
    """

    seed: int
    policy: Any
    result: Any
    snapshots: list[Any] = field(default_factory=list)
    trained: tuple[str, ...] = ("player",)

    def seat_policies(self) -> dict[str, Any]:
        """Seat -> policy, for either kind of game."""
        return dict(self.policy) if isinstance(self.policy, Mapping) else {"player": self.policy}

    def trained_return(self) -> float:
        """Mean return of the trained seats."""
        return float(np.mean([self.result.returns[s] for s in self.trained]))


#: ``seats_for(seed, k) -> (seat -> policy, trained seats)`` for one multi-player episode.
SeatsFor = Callable[[int, int], tuple[Mapping[str, Any], Sequence[str]]]


def rotating_seats(
    game: str,
    trained: Callable[[int, int], Any],
    opponents: str,
    options: Mapping[str, Any] | None = None,
) -> SeatsFor:
    """Seats of a multi-player episode of ``trained`` against a fixed agent in ``game`` (a key).

    Episode ``k`` gives the trained policy (``trained(seed, k)``) seat ``k mod n``, so a run
    of ``n`` episodes plays every seat once; every other seat is the harness agent
    ``opponents`` with ``options``, seeded per seat.
    """
    seats = GAMES[game].seats

    def seats_for(seed: int, k: int) -> tuple[dict[str, Any], list[str]]:
        mine = seats[k % len(seats)]
        policies = {}
        for seat in seats:
            if seat == mine:
                policies[seat] = trained(seed, k)
            else:
                policies[seat] = make_agent(opponents, game, derive_seed(seed, seat), options)
        return policies, [mine]

    return seats_for


def play_episodes(
    game: str,
    policy_for: Callable[[int, int], Any],
    seeds: Sequence[int],
    max_steps: int | None,
    wrap: Callable[[Any], Any] | None = None,
    *,
    seats_for: SeatsFor | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
) -> list[Episode]:
    """Play one episode per seed through the harness loop (``policy_for(seed, k)`` builds it).

    ``game`` is the game key (a run resolves the name once, in its config). In a multi-player
    game every seat gets its own ``policy_for(derive_seed(seed, seat), k)`` (self-play: all
    seats trained) unless ``seats_for`` gives the seats' policies and which of them are
    trained; ``max_steps`` then caps the decisions (``None``: the game's own end). ``wrap``
    wraps each fresh env (a snapshot recorder); an env with a ``snapshots`` list leaves it on
    the episode.
    """
    spec = GAMES[game]
    out = []
    for k, seed in enumerate(seeds):
        env = make_env(spec, max_steps if spec.kind == "gym" else None, dict(env_kwargs or {}))
        if wrap is not None:
            env = wrap(env)
        try:
            if spec.kind == "gym":
                policy = policy_for(seed, k)
                policy.reset(seed=None)
                result = run_owning_loop(play_gym(env, policy, seed))
                trained: tuple[str, ...] = ("player",)
            else:
                if seats_for is not None:
                    seats, chosen = seats_for(seed, k)
                    policy, trained = dict(seats), tuple(chosen)
                else:
                    policy = {s: policy_for(derive_seed(seed, s), k) for s in spec.seats}
                    trained = tuple(spec.seats)
                for seat_policy in policy.values():
                    seat_policy.reset(seed=None)  # each keeps the seed it was built with
                result = run_owning_loop(play_aec(env, policy, seed, max_steps))
            snapshots = list(getattr(env, "snapshots", []))
            out.append(Episode(seed, policy, result, snapshots, trained))
        finally:
            env.close()
    return out


def episode_trajectory(episode_id: str, game: str, ep: Episode, agent: str) -> Trajectory:
    """The episode as a trajectory: trained seats named ``agent``, others by policy name."""
    names = {
        seat: agent if seat in ep.trained else str(getattr(p, "name", type(p).__name__))
        for seat, p in ep.seat_policies().items()
    }
    finals = {
        seat: dict(info.get("predicates", {}))
        for seat, info in ep.result.final_info.items()
        if isinstance(info, Mapping)
    }
    return Trajectory(episode_id, game, ep.seed, names, ep.result.steps,
                      {"final_predicates": finals})  # fmt: skip


def _after(steps: Sequence[Step], t: int, final: Mapping[str, Any]) -> Mapping[str, Any]:
    return steps[t + 1].predicates if t + 1 < len(steps) else final


def episode_reward(
    steps: Sequence[Step],
    contracts: Mapping[str, frozenset[str]],
    weights: ActionTakingWeights = ActionTakingWeights(),  # noqa: B008 (frozen)
    final: Mapping[str, Any] | None = None,
) -> float:
    """Sum of per-step action-taking rewards (Appendix D) over one recorded episode.

    A step's skill is its decision record's ``skill`` (a bank skill id; none for ``""`` or a
    step without a record); contract progress is measured from the predicates where the skill
    became active to those after the step.
    """
    total, active, start = 0.0, None, None
    end = final if final is not None else (steps[-1].predicates if steps else {})
    for t, step in enumerate(steps):
        skill = _skill_of(step) or None
        switched = skill is not None and active is not None and skill != active
        if skill != active:
            active, start = skill, step.predicates
        contract = contracts.get(str(skill), frozenset()) if skill else frozenset()
        before = satisfied_effects(contract, start or {}, step.predicates)
        now = satisfied_effects(contract, start or {}, _after(steps, t, end))
        total += action_taking_reward(
            step.reward, contract, before, now, switched=switched, weights=weights
        ).total
    return total


def _record(step: Step) -> DecisionRecord | None:
    return DecisionRecord.from_extras(step.extras)


def _skill_of(step: Step) -> str:
    record = _record(step)
    return record.skill if record is not None else ""


def _selects(step: Step) -> bool:
    record = _record(step)
    return record is not None and any(c.purpose == "skill_selection" for c in record.calls)


def retrieval_reward_at(
    steps: Sequence[Step], t: int, bank: Any, final: Mapping[str, Any]
) -> float:
    """Reward of the skill chosen at step ``t``, measured over the steps it stayed active."""
    record = _record(steps[t])
    assert record is not None  # only called for a step whose record holds a selection
    sid = record.skill
    end = t
    while end + 1 < len(steps) and _skill_of(steps[end + 1]) == sid:
        if _selects(steps[end + 1]):
            break
        end += 1
    skill = bank.skills.get(sid) if bank is not None and sid else None
    contract = skill.contract.literals() if skill is not None else frozenset()
    done = satisfied_effects(contract, steps[t].predicates, _after(steps, end, final))
    fraction = len(done) / len(contract) if contract else 0.0
    after = _record(steps[end + 1]) if end + 1 < len(steps) else None
    aborted = after is not None and after.switch_reason == "abort"
    confidence = float(min(1.0, max(0.0, record.retrieval_confidence)))
    return skill_retrieval_reward(
        float(sum(s.reward for s in steps[t : end + 1])),
        end - t + 1,
        skill.protocol.expected_duration if skill is not None else 1,
        fraction,
        aborted_precondition=aborted,
        confidence=confidence,
    ).total


def recorded_trajectories(paths: Sequence[str], game: str) -> list[Trajectory]:
    """Trajectories of ``game`` in the given MCAP files or folders (searched recursively).

    Raises:
        FileNotFoundError: a path that does not exist, or one with no trajectory of ``game``.
    """
    out: list[Trajectory] = []
    for raw in paths:
        path = Path(raw)
        if not path.exists():
            raise FileNotFoundError(f"teacher trajectories {raw!r} do not exist")
        files = sorted(path.rglob("*.mcap")) if path.is_dir() else [path]
        found = [t for t in map(read_mcap, files) if t.game == game]
        if not found:
            raise FileNotFoundError(f"no {game} trajectory under {raw!r}")
        out += found
    return out


class TeacherBackend:
    """A chat backend whose next reply is set by :class:`TeacherAgent` (cold-start data)."""

    name = "teacher"

    def __init__(self, adapters: AdapterMap = DEFAULT_ADAPTERS) -> None:
        self.meter = UsageMeter()
        self.replies: dict[str, str] = {}
        self.adapters = list(adapters.names(DECISION_FUNCTIONS))

    def chat(self, messages: Sequence[Mapping[str, str]], **options: Any) -> ChatResult:
        """The reply queued for this call's purpose (action by default)."""
        # The reply format is stated in the system message, so every message is read.
        text = "\n".join(str(m.get("content", "")) for m in messages)
        purpose = "skill" if "SKILL:" in text and "ACTION:" not in text else "action"
        reply = self.replies.get(purpose, "")
        return ChatResult([reply], Usage(), self.name, options.get("adapter"))

    async def achat(self, messages: Sequence[Mapping[str, str]], **options: Any) -> ChatResult:
        """Same as :meth:`chat`."""
        return self.chat(messages, **options)

    def close(self) -> None:
        """Nothing to release."""


class TeacherAgent:
    """The decision agent driven by a teacher policy, recording the agent's prompts/replies.

    The teacher (a scripted baseline, or any stronger policy) picks the action; the reply the
    agent should have given is ``INTENTION: <rule intention>`` then ``ACTION: <its number>``
    (and ``REASONING: <rule intention>`` then ``SKILL: 1``, the retriever's top-ranked
    skill, at a skill choice). ``last_extras`` is the
    wrapped agent's, so trajectories look exactly like the agent's own.
    """

    def __init__(self, teacher: Any, agent: Any) -> None:
        self.teacher, self.agent = teacher, agent
        self.backend: TeacherBackend = agent.backend

    @property
    def last_extras(self) -> dict[str, Any]:
        """The agent's record of the last decision."""
        return self.agent.last_extras

    def reset(self, seed: int | None = None) -> None:
        """Reset teacher and agent."""
        self.teacher.reset(seed=seed)
        self.agent.reset(seed=seed)

    def observe(self, reward: float, terminated: bool, truncated: bool, info: Any) -> None:
        """Pass the outcome to the agent (its skill tracker needs it)."""
        self.agent.observe(reward, terminated, truncated, info)

    def act(self, observation: Any, info: Mapping[str, Any]) -> Any:
        """Teacher's action, replayed through the agent so its prompt is recorded."""
        answer = teacher_answer(self.teacher.act(observation, info), observation, info)
        intention = rule_intention(self.agent.game, dict(info.get("predicates") or {}))
        self.backend.replies = {
            "action": f"INTENTION: {intention}\nACTION: {answer}",
            "skill": f"REASONING: {intention}\nSKILL: 1",
        }
        return self.agent.act(observation, info)


def teacher_answer(action: Any, observation: Any, info: Mapping[str, Any]) -> str:
    """What follows ``ACTION:`` in a reply that asks for ``action``, in the prompt's format.

    A Discrete action is its option number; Diplomacy orders are their canonical lines (the
    parser reads each line); an Avalon or press action is its own text.
    """
    if isinstance(observation, Mapping) and "action_mask" in observation:
        ids = [int(i) for i in legal_action_ids(observation)]
        chosen = int(np.asarray(action))
        return str(ids.index(chosen) + 1 if chosen in ids else 1)
    return str(action).strip()
