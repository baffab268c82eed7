"""Parallel (simultaneous-move) form of the turn-structured multi-player envs.

Avalon and Diplomacy are AEC envs: one agent acts per ``step``. Some of their turns are
simultaneous in the rules, though: every Avalon player votes on a team (secretly, revealed
together), the team plays its quest cards, every Diplomacy power sends a round of press
(delivered when the round ends) and writes its orders (adjudicated together). A *group* is
such a set of turns: what one actor does is hidden from the others until the group is over,
so they may as well choose at the same time. Every other turn (an Avalon speaker, who must
hear the previous one; the leader's proposal; the assassination) is a group of one.

:class:`ParallelTurnEnv` turns such an AEC env into a :class:`pettingzoo.ParallelEnv`: one
parallel step is one group, played by stepping the AEC env once per actor, in AEC order, so
both forms give the same game for the same actions (one copy of the rules, not two). The
seats outside the group send actions that are ignored; every info's ``acting`` lists the
group's actors. Each actor observes what the AEC form shows it on its own turn, found by
playing the earlier actors' turns with a placeholder on a snapshot and restoring it (their
actions are hidden from it anyway, so the placeholder changes nothing it sees).

The AEC env provides :meth:`GroupedAEC.acting_agents` (the group now) and counts groups with
:func:`count_cycles`, which is what ``max_cycles`` limits in both forms: a *cycle* is one
group, i.e. one parallel step, as a cycle is one parallel step in PettingZoo's own envs.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, TypeVar

from gymnasium import spaces
from pettingzoo import ParallelEnv

__all__ = [
    "PLACEHOLDER_ACTION",
    "CycleCount",
    "GroupedAEC",
    "ParallelTurnEnv",
    "check_max_cycles",
    "count_cycles",
    "present",
]

#: What the preview sends for the earlier actors of a group. Both games accept it (Avalon reads
#: a reject or a Success card, Diplomacy no press or no orders), and the snapshot it is played
#: on is restored, so it never reaches the game.
PLACEHOLDER_ACTION = ""


@dataclass
class CycleCount:
    """Groups completed since ``reset`` and the actors of the current group yet to act.

    A plain mutable object kept on the AEC env as ``_cycles``, so snapshots copy it with the
    rest of the AEC bookkeeping (it is in :data:`cosplay_envs.core.AEC_STATE_FIELDS`).
    """

    cycles: int = 0
    group: list[str] = field(default_factory=list)


class GroupedAEC(Protocol):
    """What :class:`ParallelTurnEnv` and :func:`count_cycles` need from an AEC env."""

    metadata: dict[str, Any]
    render_mode: str | None
    max_cycles: int | None
    possible_agents: list[str]
    agents: list[str]
    agent_selection: str
    rewards: dict[str, float]
    terminations: dict[str, bool]
    truncations: dict[str, bool]
    infos: dict[str, dict[str, Any]]
    _cycles: CycleCount

    def acting_agents(self) -> list[str]:
        """The actors of the group that starts now, in AEC order (``[]`` when it is over)."""
        ...

    def reset(self, seed: int | None = None, options: Mapping[str, Any] | None = None) -> None:
        """Start a game."""
        ...

    def step(self, action: Any) -> None:
        """Apply the selected agent's action."""
        ...

    def observe(self, agent: str) -> Any:
        """``agent``'s observation now."""
        ...

    def observation_space(self, agent: str) -> spaces.Space:
        """``agent``'s (cached) observation space."""
        ...

    def action_space(self, agent: str) -> spaces.Space:
        """``agent``'s (cached) action space."""
        ...

    def snapshot(self) -> Any:
        """Everything that decides the rest of the game."""
        ...

    def restore(self, snapshot: Any) -> None:
        """Go back to ``snapshot``."""
        ...

    def render(self) -> Any:
        """The text of the agent to act (``ansi``), a frame (``rgb_array``), or ``None``."""
        ...

    def close(self) -> None:
        """Release resources."""
        ...

    def _deads_step_first(self) -> str: ...


def check_max_cycles(value: int | None) -> int | None:
    """``value`` if it is ``None`` or a positive ``int``, else a ``ValueError`` naming it."""
    if value is None or (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
        return value
    raise ValueError(f"max_cycles must be None or an integer >= 1, got {value!r}")


_Env = TypeVar("_Env", bound=GroupedAEC)


def count_cycles(step: Callable[[_Env, Any], None]) -> Callable[[_Env, Any], None]:
    """Decorate an AEC ``step`` to count groups and truncate everyone after ``max_cycles``.

    The group is read from ``acting_agents()`` before its first turn is played (the rules
    only know who else acts in it then); a dead agent's step plays no turn and counts for
    nothing. The truncation comes after the step that completes the ``max_cycles``-th group,
    as PettingZoo's dead-agent steps expect: every live agent is truncated at once and then
    selected for its last ``step(None)``. The env's ``reset`` must set ``_cycles``.
    """

    @functools.wraps(step)
    def counted(self: _Env, action: Any) -> None:
        agent = self.agent_selection
        live = not (self.terminations[agent] or self.truncations[agent])
        count = self._cycles
        if live and not count.group:
            count.group = self.acting_agents()
        step(self, action)
        if not live:
            return
        count.group.pop(0)  # the actors step in AEC order, so this is ``agent``
        if count.group:
            return
        count.cycles += 1
        if self.max_cycles is not None and count.cycles >= self.max_cycles:
            alive = [a for a in self.agents if not (self.terminations[a] or self.truncations[a])]
            for other in alive:
                self.truncations[other] = True
            if alive:
                self._deads_step_first()

    return counted


def present(render_mode: str | None, text: str) -> str | None:
    """``render()``'s answer for ``text``: printed in ``human`` mode, returned in ``ansi``."""
    if render_mode == "human":
        print(text)
        return None
    return text if render_mode == "ansi" else None


class ParallelTurnEnv(ParallelEnv[str, Any, Any]):
    """A grouped AEC env played one group (one parallel step) at a time.

    Args:
        aec_env: the raw AEC env (not order-enforced: this class keeps the order). It is
            the only game state; ``aec_env`` is kept public for inspection.

    Observations, rewards and flags have the AEC form's spaces and meaning: ``step`` returns,
    for every agent alive before it, its observation after the group (an actor of the next
    group: what the AEC form shows it on its turn), the sum of its rewards over the group's
    AEC steps, and its flags. ``info["acting"]`` (every agent's) lists the next group's actors
    in AEC order; only their actions are read (each must be a ``str``), the rest are ignored.
    """

    def __init__(self, aec_env: GroupedAEC) -> None:
        self.aec_env = aec_env
        self.metadata = aec_env.metadata
        self.render_mode = aec_env.render_mode
        self.possible_agents = list(aec_env.possible_agents)
        self.agents: list[str] = []
        self.acting: list[str] = []

    @property
    def max_cycles(self) -> int | None:
        """The AEC env's cycle cap: the game is truncated after this many parallel steps.

        Settable, as in PettingZoo's own envs (``parallel_api_test`` sets it).
        """
        return self.aec_env.max_cycles

    @max_cycles.setter
    def max_cycles(self, value: int | None) -> None:
        self.aec_env.max_cycles = check_max_cycles(value)

    def observation_space(self, agent: str) -> spaces.Space:
        """The AEC env's (cached, so always the same object) observation space."""
        return self.aec_env.observation_space(agent)

    def action_space(self, agent: str) -> spaces.Space:
        """The AEC env's (cached, so always the same object) action space."""
        return self.aec_env.action_space(agent)

    def reset(
        self, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
        """Reset the AEC env with ``seed`` and ``options``: every agent's view and info."""
        self.aec_env.reset(seed=seed, options=options)
        return self._views(list(self.aec_env.agents))

    def step(self, actions: Mapping[str, Any]) -> tuple[dict[str, Any], ...]:
        """Play the current group: each actor's ``actions[agent]``, in AEC order.

        Raises:
            ValueError: an actor has no action or a non-``str`` one; nothing is played then.
        """
        env, before = self.aec_env, list(self.agents)
        if not before:
            return {}, {}, {}, {}, {}
        missing = [agent for agent in self.acting if not isinstance(actions.get(agent), str)]
        if missing:
            got = {agent: type(actions.get(agent)).__name__ for agent in missing}
            raise ValueError(
                f"the acting agents {self.acting} each need a str action; got {got} "
                "(see info['valid_actions'])"
            )
        rewards = dict.fromkeys(before, 0.0)
        for agent in self.acting:
            if env.agent_selection != agent:  # acting_agents() disagrees with the rules
                raise RuntimeError(
                    f"expected {agent} to act, the env selected {env.agent_selection}"
                )
            env.step(actions[agent])
            for other in before:
                rewards[other] += float(env.rewards.get(other, 0.0))
        terminations = {agent: bool(env.terminations[agent]) for agent in before}
        truncations = {agent: bool(env.truncations[agent]) for agent in before}
        observations, infos = self._views(before)
        return observations, rewards, terminations, truncations, infos

    def _views(self, agents: list[str]) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
        """Observations and infos of ``agents``; retire the dead; find the next group.

        Dead agents are observed before their AEC dead step (which deletes their info), and
        the actors' own-turn views are previewed after it (the preview steps the actors).
        """
        env = self.aec_env
        observations = {agent: env.observe(agent) for agent in agents}
        infos = {agent: dict(env.infos[agent]) for agent in agents}
        while env.agents and (
            env.terminations[env.agent_selection] or env.truncations[env.agent_selection]
        ):
            env.step(None)
        self.agents = list(env.agents)
        self.acting = [agent for agent in env.acting_agents() if agent in self.agents]
        if len(self.acting) > 1:
            snapshot = env.snapshot()
            for earlier, actor in zip(self.acting, self.acting[1:], strict=False):
                if env.agent_selection != earlier:
                    raise RuntimeError(f"expected {earlier} to act, got {env.agent_selection}")
                env.step(PLACEHOLDER_ACTION)
                observations[actor] = env.observe(actor)
                infos[actor] = dict(env.infos[actor])
            env.restore(snapshot)
        for info in infos.values():
            info["acting"] = list(self.acting)
        return observations, infos

    def render(self) -> Any:
        """The AEC env's render: the group's first actor's text, or the frame (``rgb_array``)."""
        return self.aec_env.render()

    def close(self) -> None:
        """Close the AEC env."""
        self.aec_env.close()
