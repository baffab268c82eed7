"""Play one episode of one game with one policy per seat, and describe what happened.

This is the only episode loop in the project (training collects its rollouts through it). It
speaks the public APIs only: ``gymnasium.make`` + ``reset``/``step`` for single-player games,
PettingZoo's ``agent_iter``/``last``/``step`` for Avalon and Diplomacy. Policies are awaited
through :func:`decide`, so an LLM policy's ``aact`` overlaps with other episodes in flight.
"""

from __future__ import annotations

import asyncio
import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym

from cosplay_agents.core.policy import Policy
from cosplay_agents.core.trajectory import Step
from cosplay_agents.harness.games import GameSpec

__all__ = ["EpisodeResult", "decide", "play_aec", "play_gym"]

#: Hard ceiling on decisions per episode: a broken env that never ends fails loudly instead
#: of hanging a run.
MAX_DECISIONS = 100_000


@dataclass
class EpisodeResult:
    """The raw outcome of one episode (the runner turns it into a record and an MCAP file)."""

    returns: dict[str, float]
    rewards: dict[str, list[float]]
    decisions: dict[str, int]
    final_info: dict[str, Mapping[str, Any]]
    steps: list[Step]
    terminated: bool = False
    truncated: bool = False
    illegal: dict[str, int] = field(default_factory=dict)


async def decide(policy: Policy, observation: Any, info: Mapping[str, Any]) -> Any:
    """Ask ``policy`` for an action without blocking other episodes longer than necessary.

    Order of preference: ``await policy.aact(obs, info)`` (async policies, e.g. LLM calls);
    ``act`` in a worker thread when the policy sets ``run_in_thread = True`` (blocking I/O);
    otherwise ``act`` inline followed by one yield to the event loop (CPU-bound baselines,
    where a thread would only add overhead under the GIL).
    """
    aact = getattr(policy, "aact", None)
    if aact is not None:
        return await aact(observation, info)
    if getattr(policy, "run_in_thread", False):
        return await asyncio.to_thread(policy.act, observation, info)
    action = policy.act(observation, info)
    await asyncio.sleep(0)
    return action


def _extras(policy: Policy) -> dict[str, Any]:
    """The policy's own fields for the step just decided (``last_extras``), if it keeps them."""
    extras = getattr(policy, "last_extras", None)
    return dict(extras) if isinstance(extras, Mapping) else {}


def _text(observation: Any) -> str:
    if isinstance(observation, Mapping):
        return str(observation.get("text", ""))
    return observation if isinstance(observation, str) else ""


def _action_names(env: Any) -> list[str] | None:
    for attr in ("action_names", "ACTION_NAMES", "actions"):
        names = getattr(env, attr, None)
        if isinstance(names, list | tuple) and all(isinstance(n, str) for n in names):
            return list(names)
    return None


def _legal_ids(observation: Any) -> list[int]:
    mask = observation.get("action_mask") if isinstance(observation, Mapping) else None
    return [] if mask is None else [i for i, m in enumerate(mask) if m]


def _action_name(
    action: int | str, names: list[str] | None, legal: list[int], valid: list[str]
) -> str:
    """Return a readable name for ``action``.

    The env's ``action_names`` if it has them; else the entry of ``info["valid_actions"]``
    (listed in action-id order) matching the id's rank among the legal ids; else the id.
    """
    if isinstance(action, str):
        return action
    if names and 0 <= action < len(names):
        return names[action]
    if len(legal) == len(valid) and action in legal:
        return str(valid[legal.index(action)])
    return str(action)


def _plain_action(action: Any) -> int | str:
    if isinstance(action, str):
        return action
    try:
        return int(action)
    except (TypeError, ValueError):
        return str(action)


def _observe(policy: Policy, reward: float, terminated: bool, truncated: bool, info: Any) -> None:
    observe = getattr(policy, "observe", None)
    if observe is not None:
        observe(reward, terminated, truncated, info)


def make_env(spec: GameSpec, max_steps: int | None, env_kwargs: Mapping[str, Any]) -> Any:
    """Build a fresh env (never shared across episodes)."""
    if spec.kind == "gym":
        import cosplay_envs  # noqa: F401  (registers the ids)

        kwargs = dict(env_kwargs)
        if max_steps is not None:
            kwargs["max_episode_steps"] = max_steps
        return gym.make(spec.target, disable_env_checker=True, **kwargs)
    module, _, function = spec.target.partition(":")
    factory: Callable[..., Any] = getattr(importlib.import_module(module), function)
    return factory(**dict(env_kwargs))


async def play_gym(env: Any, policy: Policy, seed: int, seat: str = "player") -> EpisodeResult:
    """Play a single-player Gymnasium episode to its end."""
    observation, info = env.reset(seed=seed)
    names = _action_names(env.unwrapped)
    steps: list[Step] = []
    rewards: list[float] = []
    illegal = 0
    terminated = truncated = False
    while not (terminated or truncated):
        if len(steps) >= MAX_DECISIONS:
            raise RuntimeError(f"episode exceeded {MAX_DECISIONS} decisions without ending")
        action = await decide(policy, observation, info)
        extras = _extras(policy)
        text, predicates = _text(observation), dict(info.get("predicates", {}))
        legal, valid = _legal_ids(observation), list(info.get("valid_actions", ()))
        observation, reward, terminated, truncated, info = env.step(action)
        reward = float(reward)
        illegal += "illegal_reason" in info
        _observe(policy, reward, terminated, truncated, info)
        plain = _plain_action(action)
        name = _action_name(plain, names, legal, valid)
        steps.append(
            Step(
                len(steps),
                seat,
                text,
                plain,
                name,
                reward,
                predicates,
                terminated,
                truncated,
                extras,
            )
        )
        rewards.append(reward)
    return EpisodeResult(
        returns={seat: float(sum(rewards))},
        rewards={seat: rewards},
        decisions={seat: len(steps)},
        final_info={seat: info},
        steps=steps,
        terminated=bool(terminated),
        truncated=bool(truncated),
        illegal={seat: illegal},
    )


async def play_aec(
    env: Any, policies: Mapping[str, Policy], seed: int, max_decisions: int | None = None
) -> EpisodeResult:
    """Play a PettingZoo AEC episode to its end.

    Rewards are read the PettingZoo way, from ``last()`` at each seat's turn (including its
    final, dead turn), which is the reward accumulated since the seat last acted. Each
    decision is credited with what its seat receives until its next decision, so a seat's
    per-decision rewards sum to its return. ``max_decisions`` (the suite's ``max_steps``)
    truncates the episode in the harness when set.
    """
    env.reset(seed=seed)
    seats = list(env.possible_agents)
    returns = {s: 0.0 for s in seats}
    pending = {s: 0.0 for s in seats}
    rewards: dict[str, list[float]] = {s: [] for s in seats}
    acted: set[str] = set()
    final_info: dict[str, Mapping[str, Any]] = {}
    illegal = {s: 0 for s in seats}
    raw: list[dict[str, Any]] = []
    truncated = False
    for agent in env.agent_iter(max_iter=MAX_DECISIONS):
        observation, reward, term, trunc, info = env.last()
        final_info[agent] = info
        returns[agent] += float(reward)
        pending[agent] += float(reward)
        if term or trunc:
            env.step(None)
            continue
        if max_decisions is not None and len(raw) >= max_decisions:
            truncated, current = True, agent
            break
        policy = policies[agent]
        if agent in acted:
            _observe(policy, pending[agent], False, False, info)
            rewards[agent].append(pending[agent])
            pending[agent] = 0.0
        action = await decide(policy, observation, info)
        raw.append(
            {
                "t": len(raw),
                "agent": agent,
                "text": _text(observation),
                "action": _plain_action(action),
                "predicates": dict(info.get("predicates", {})),
                "extras": _extras(policy),
            }
        )
        acted.add(agent)
        env.step(action)
        illegal[agent] += "illegal_reason" in env.infos.get(agent, {})
    else:
        if env.agents:
            raise RuntimeError(f"episode exceeded {MAX_DECISIONS} decisions without ending")
    if truncated:  # rewards earned but not yet collected by a last() call
        for seat, value in getattr(env, "_cumulative_rewards", {}).items():
            if seat == current:  # its last() reward was counted above
                continue
            returns[seat] += float(value)
            pending[seat] += float(value)
        for seat, seat_info in env.infos.items():
            final_info[seat] = seat_info
    for seat in seats:
        if seat in acted:
            rewards[seat].append(pending[seat])
            info = final_info.get(seat, {})
            _observe(policies[seat], pending[seat], not truncated, truncated, info)
    credited = {
        index: rewards[seat][k]
        for seat in seats
        for k, index in enumerate(i for i, r in enumerate(raw) if r["agent"] == seat)
    }
    steps = [
        Step(
            t=r["t"],
            agent=r["agent"],
            text=r["text"],
            action=r["action"],
            action_name=str(r["action"]),
            reward=credited[r["t"]],
            predicates=r["predicates"],
            terminated=(not truncated) and r["t"] == len(raw) - 1,
            truncated=truncated and r["t"] == len(raw) - 1,
            extras=r["extras"],
        )
        for r in raw
    ]
    return EpisodeResult(
        returns=returns,
        rewards=rewards,
        decisions={s: len(rewards[s]) for s in seats},
        final_info=final_info,
        steps=steps,
        terminated=not truncated,
        truncated=truncated,
        illegal=illegal,
    )
