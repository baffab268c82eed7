"""Five-player Avalon as a PettingZoo AEC environment with table talk.

The rules live in :mod:`cosplay_envs.avalon.rules` (state machine) and
:mod:`cosplay_envs.avalon.text` (parsing and views); scenarios are
:mod:`cosplay_envs.avalon.scenario` and each player's info :mod:`cosplay_envs.avalon.info`.
This module only maps them onto the AEC API. ``env()`` is the entry point; ``raw_env`` is the
unwrapped class.

``parallel_env()`` is the same game as a PettingZoo ``ParallelEnv``
(:mod:`cosplay_envs.parallel`): the team vote and the quest are one parallel step each (votes
and cards are secret until all are in); every other turn has one actor (speakers talk one after
another and hear each other, the leader proposes, the Assassin names a target), so most steps
read one seat's action and ignore the rest. ``metadata["is_parallelizable"]`` stays ``False``:
it tells PettingZoo's generic ``aec_to_parallel`` that it may not convert this env (it expects
every agent to act once per cycle); use ``parallel_env()`` instead.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle, seeding
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.utils.wrappers import OrderEnforcingWrapper

from cosplay_envs import parallel as turns
from cosplay_envs.avalon import rules
from cosplay_envs.avalon import text as views
from cosplay_envs.avalon.info import player_info
from cosplay_envs.avalon.render import avalon_frame
from cosplay_envs.avalon.scenario import load_scenario
from cosplay_envs.core import (
    AEC_STATE_FIELDS,
    apply_state,
    capture_state,
    check_snapshot,
    printable,
    rng_from_state,
    rng_state,
    text_observation_space,
    text_space,
)

__all__ = ["ACTION_MAX_LENGTH", "PETTINGZOO_ID", "AvalonSnapshot", "env", "parallel_env", "raw_env"]

#: Id under which ``cosplay_envs`` registers ``env`` in PettingZoo's registry (pettingzoo>=1.27).
PETTINGZOO_ID = "cosplay/Avalon-v0"

#: ``max_length`` of the Text action space. It bounds what ``action_space.sample()`` produces;
#: longer strings are still accepted (discussion keeps the first 240 characters).
ACTION_MAX_LENGTH = 1024

_AGENTS = [f"player_{seat}" for seat in range(rules.N_PLAYERS)]
#: What a snapshot copies besides the generator: the AEC bookkeeping and the game.
_SNAPSHOT_FIELDS = (*AEC_STATE_FIELDS, "game", "_scores", "_outcomes")


@dataclass(frozen=True)
class AvalonSnapshot:
    """An Avalon game in progress, from :meth:`raw_env.snapshot`.

    Attributes:
        state: ``(attribute, deep copy)`` pairs: the game (roles, quests, votes, talk, whose
            turn), ``agents``, ``agent_selection``, rewards, ``_cumulative_rewards``,
            terminations, truncations, infos, scores and each agent's last outcome.
        rng: the generator's state (:func:`~cosplay_envs.core.rng_state`), or ``None`` when
            none was made; it deals the next ``reset()`` without a seed.
        config: ``(("rounds", n), ("max_cycles", m))`` of the env it came from.
    """

    state: tuple[tuple[str, Any], ...]
    rng: dict[str, Any] | None
    config: tuple[tuple[str, Any], ...]


def env(**kwargs: Any) -> AECEnv:
    """The Avalon AEC env wrapped in PettingZoo's ``OrderEnforcingWrapper``.

    No ``TerminateIllegalWrapper`` (it needs an action mask, and text actions are normalised
    instead of punished) and no ``AssertOutOfBoundsWrapper`` (an LLM's reply may contain
    characters outside the Text charset; the env cleans them rather than rejecting them).
    """
    return OrderEnforcingWrapper(raw_env(**kwargs))


def parallel_env(**kwargs: Any) -> ParallelEnv:
    """Avalon as a PettingZoo ``ParallelEnv``: one vote, quest or single turn per step.

    Takes ``raw_env``'s arguments; see :class:`cosplay_envs.parallel.ParallelTurnEnv`.
    """
    return turns.ParallelTurnEnv(raw_env(**kwargs))


class raw_env(AECEnv, EzPickle):  # noqa: N801  (PettingZoo's naming convention)
    """Avalon for five players: Merlin, two Servants (good) against a Minion and an Assassin.

    ## Description
    The official five-player rules of The Resistance: Avalon with table talk. Each quest
    (team sizes 2-3-2-3-3) starts with a discussion, then the leader proposes a team, everyone
    votes (secretly, revealed together), and an approved team plays quest cards (secretly; only
    the number of Fail cards is shown; one Fail sinks the quest). Three successful quests lead
    to the assassination: after the evil players speak, the Assassin names a good player, and
    naming Merlin wins for evil. Three failed quests, or five rejected teams in a row on one
    quest, win for evil. Knowledge: Merlin sees both evil players, the evil players see each
    other, the Servants see nothing.

    Turn order: discussion (every player speaks once per round, starting with the leader;
    ``rounds`` rounds per proposal), proposal (leader), vote (every player, from the leader),
    quest (team members, from the leader). The leader passes clockwise (seat + 1) after every
    proposal, approved or rejected. Before the assassination the Minion, then the Assassin,
    speak ``rounds`` times; everyone hears them.

    ## Observation
    ``Dict(observation=Box(0, high, (84,), int8), text=Text(charset=string.printable))``.
    ``observation`` blocks (see ``cosplay_envs.avalon.rules.OBS_LAYOUT``): seat, role, known
    evil seats, quest results (0 not played, else 1 + Fail cards), the five quest teams, current
    quest, leader, rejections in a row, phase, proposed team, the last revealed vote (1 approve,
    2 reject), whose turn it is, the player's own secret vote, winner (1 good, 2 evil) and
    assassination target. ``text`` is the prompt: role and private knowledge, quest results,
    current quest, leader, proposal, rejections in a row, all revealed votes, the discussion
    and what is asked now.

    ## Actions
    ``Text(max_length=1024)``. Canonical forms are listed in ``info["valid_actions"]`` of the
    agent to act (empty for the others): ``say <message>`` / ``pass`` in discussion (the list
    holds ``pass``, ``say I am on the good side.`` and ``say I trust|suspect player k.``; any
    ``say <message>`` is accepted, ``info["action_templates"]`` says so; before the kill the
    evil players' menu adds ``say I think player k is Merlin.``), ``propose 0,2,3``
    (every team of the right size), ``approve`` / ``reject``, ``success`` (``fail`` too for
    evil), ``assassinate k`` (good seats only). Messy text is normalised: "I approve." is
    approve, "I do not approve" is reject, "Team: [1, 3]" is ``propose 1,3``. Defaults for
    unreadable actions, reported in ``info["illegal_reason"]``: a proposal of the wrong size
    becomes the leader plus the next seats clockwise; an unreadable vote is a reject (a team
    needs approvals, and silence is not one); an unreadable card is Success, and a good player's
    Fail is played as Success; an unreadable or evil assassination target is refused and the
    Assassin asked again, and after three refusals the lowest good seat is named. Any ``str``
    is accepted (characters outside the charset become ``?``); a non-``str`` raises
    ``ValueError``.

    ## Rewards
    0 on every step; at the end +1 to each player of the winning side and 0 to the others.

    ## Episode end
    All agents terminate together when a side wins (a game is finite: at most 25 proposals).
    With ``max_cycles`` set, all are truncated after that many cycles (a vote or a quest is
    one cycle, any other turn is one: a cycle is one step of ``parallel_env()``).

    ## Info
    Per agent: ``valid_actions``, ``action_templates``, ``predicates``, ``score`` (reward so
    far), ``seat``, ``role``, ``known_evil``, ``phase``, ``quest`` (1-5), ``team_size``,
    ``leader``, ``proposal``, ``rejections``, ``quests`` (``{"team", "fails"}`` per played
    quest), ``votes`` (every revealed vote: quest, attempt, leader, team, votes, approved),
    ``last_action`` (the canonical form of the agent's last action) and ``illegal_reason``
    when it was overridden. When the game is over: ``winner`` (``"good"``/``"evil"``),
    ``reason``, ``roles`` (all five) and ``assassination_target``.

    ## Predicates
    ``phase``, ``role``, ``side``, ``quest``, ``team_size``, ``quests_won``, ``quests_lost``,
    ``rejections_in_a_row``, ``is_leader``, ``my_turn``, ``team_proposed``, ``on_team``,
    ``team_known_evil`` (known evil players on the proposed team), ``known_evil_count``,
    ``last_quest_failed``, ``game_over``, ``won``.

    ## Text format
    Abridged (``docs/envs/avalon.md`` has the full text)::

        Avalon, 5 players. You are player_0.
        You are a Servant of Arthur (good side). You know no one else's role.
        Rules: 3 good (Merlin, 2 Servants) vs 2 evil (Minion, Assassin). Team sizes ...
        Score: good 1, evil 1.
        Quests:
          quest 1: FAIL (team 0,3, 1 fail cards)
          quest 2: success (team 0,2,4, 0 fail cards)
          quest 3: not played (team of 2)
          ...
        Current quest: 3 (team of 2), proposal 1 of 5, rejections in a row: 0.
        Leader: player_0.
        Proposed team: 0,4.
        Votes cast: 0 of 5 (secret until all vote).
        Team votes:
          quest 1 proposal 1: leader player_3 proposed 0,3 -> approved (approve: 0,1,3; ...)
        Discussion:
          [q3p1] player_2: I suspect player 3.
        Now: Vote on team 0,4: 'approve' or 'reject'.

    ## Scenario format
    ``reset(options={"state": {"roles": [5 role names], "leader": seat}})``, optionally with
    ``"fails"`` (Fail counts, 0-2, of quests already played, e.g. ``[0, 1]``) and ``"rejections"``
    (0-4) to start mid-game. Without a state, roles and the first leader come from the seed.

    ## Arguments
    ``cosplay_envs.avalon_v0.env(render_mode=None, rounds=1, max_cycles=None)``: ``rounds``
    discussion rounds per proposal (0 turns discussion off); ``max_cycles`` see Episode end.
    ``render()`` gives the text observation of the agent to act: returned with
    ``render_mode="ansi"``, printed with ``"human"``; ``"rgb_array"`` draws the table
    (:mod:`cosplay_envs.avalon.render`). ``parallel_env()`` takes the same.

    ## Snapshots
    ``snapshot()`` returns a frozen :class:`AvalonSnapshot` (deep copies of the game and of
    the AEC bookkeeping and cycle count, the generator's state); ``restore(snap)`` puts the env
    back, so ``last()`` and ``observe()`` give what they gave then (``None``, as ``reset``
    returns). One snapshot restores any number of times. A snapshot of another game, or of an
    env with other ``rounds`` or ``max_cycles``, raises ``ScenarioError``;
    ``cosplay_envs.core.restore_env`` also works through the wrapper.

    ## Version history
    v0: first version (official rules, table talk, text actions).
    """

    metadata = {
        "name": "avalon_v0",
        "render_modes": ["human", "ansi", "rgb_array"],
        "render_fps": 4,
        "is_parallelizable": False,  # not by aec_to_parallel: see parallel_env()
    }

    def __init__(
        self, render_mode: str | None = None, rounds: int = 1, max_cycles: int | None = None
    ) -> None:
        EzPickle.__init__(self, render_mode=render_mode, rounds=rounds, max_cycles=max_cycles)
        super().__init__()
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        if isinstance(rounds, bool) or not isinstance(rounds, int) or rounds < 0:
            raise ValueError(f"rounds must be an integer >= 0, got {rounds!r}")
        self.render_mode = render_mode
        self.rounds = rounds
        self.max_cycles = turns.check_max_cycles(max_cycles)
        self.possible_agents = list(_AGENTS)
        numeric = spaces.Box(0, rules.OBS_HIGH, dtype=np.int8)
        self.observation_spaces = {agent: text_observation_space(numeric) for agent in _AGENTS}
        self.action_spaces = {agent: text_space(ACTION_MAX_LENGTH) for agent in _AGENTS}
        self._np_random: np.random.Generator | None = None
        self.game: rules.AvalonGame | None = None

    def observation_space(self, agent: str) -> spaces.Space:
        """The (cached) observation space of ``agent``."""
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        """The (cached) action space of ``agent``."""
        return self.action_spaces[agent]

    def reset(self, seed: int | None = None, options: Mapping[str, Any] | None = None) -> None:
        """Deal a new game from the seed, or load ``options["state"]`` (see the env card)."""
        if seed is not None or self._np_random is None:
            self._np_random, _ = seeding.np_random(seed)
        state = (options or {}).get("state")
        self.game = (
            load_scenario(state, self.rounds)
            if state is not None
            else rules.AvalonGame.random(self._np_random, rounds=self.rounds)
        )
        self.agents = list(self.possible_agents)
        self.rewards = {agent: 0.0 for agent in self.agents}
        self._cumulative_rewards = {agent: 0.0 for agent in self.agents}
        self.terminations = {agent: False for agent in self.agents}
        self.truncations = {agent: False for agent in self.agents}
        self._scores = {agent: 0.0 for agent in self.agents}
        self._outcomes: dict[str, rules.Outcome] = {}
        self._cycles = turns.CycleCount()
        self.agent_selection = _AGENTS[self._game.current_player or 0]
        self._refresh_infos()

    @property
    def _game(self) -> rules.AvalonGame:
        if self.game is None:
            raise RuntimeError("call reset() before using the env")
        return self.game

    def observe(self, agent: str) -> dict[str, np.ndarray | str]:
        """Numeric and text view of the game for ``agent`` (only what that player knows)."""
        seat = _AGENTS.index(agent)
        return {
            "observation": views.encode(self._game, seat),
            "text": printable(views.render_text(self._game, seat)),
        }

    @turns.count_cycles
    def step(self, action: str | None) -> None:
        """Apply the text action of ``agent_selection`` (``None`` for a finished agent)."""
        agent = self.agent_selection
        if self.terminations[agent] or self.truncations[agent]:
            self._was_dead_step(action)
            return
        if not isinstance(action, str):
            raise ValueError(
                f"an Avalon action must be a str (see info['valid_actions']), got "
                f"{type(action).__name__}: {action!r}"
            )
        game = self._game
        self._cumulative_rewards[agent] = 0.0
        self._clear_rewards()
        self._outcomes[agent] = game.act(_AGENTS.index(agent), printable(action))
        if game.is_over:
            for other in self.agents:
                won = game.winner == ("evil" if game.is_evil(_AGENTS.index(other)) else "good")
                self.rewards[other] = 1.0 if won else 0.0
                self._scores[other] += self.rewards[other]
                self.terminations[other] = True
        else:
            self.agent_selection = _AGENTS[game.current_player or 0]
        self._refresh_infos()
        self._accumulate_rewards()
        if game.is_over:
            self._deads_step_first()

    def snapshot(self) -> AvalonSnapshot:
        """Everything that decides the rest of the game, for :meth:`restore`."""
        if self.game is None:
            raise RuntimeError("call reset() before snapshot(): there is no game to capture")
        rng = None if self._np_random is None else rng_state(self._np_random)
        config = (("rounds", self.rounds), ("max_cycles", self.max_cycles))
        return AvalonSnapshot(capture_state(self, _SNAPSHOT_FIELDS), rng, config)

    def restore(self, snapshot: AvalonSnapshot) -> None:
        """Go back to ``snapshot`` (PettingZoo style: returns ``None``, read ``last()``)."""
        config = {"rounds": self.rounds, "max_cycles": self.max_cycles}
        check_snapshot(snapshot, AvalonSnapshot, self, config)
        apply_state(self, snapshot.state)
        self._np_random = None if snapshot.rng is None else rng_from_state(snapshot.rng)

    def _refresh_infos(self) -> None:
        game = self._game
        self.infos = {
            agent: player_info(game, seat_of(agent), self._scores[agent], self._outcomes.get(agent))
            for agent in self.agents
        }

    def acting_agents(self) -> list[str]:
        """The actors of the group (parallel step) that starts now, in AEC order.

        A vote or a quest is one group, since votes and cards stay secret until all are in:
        the seats still to act, in the order from the leader; any other turn has one actor.
        """
        game = self._game
        seat = game.current_player
        if seat is None:
            return []
        if game.phase not in {"vote", "quest"}:
            return [_AGENTS[seat]]
        group = range(rules.N_PLAYERS) if game.phase == "vote" else game.proposal or ()
        order = sorted(group, key=lambda s: (s - game.leader) % rules.N_PLAYERS)
        return [_AGENTS[s] for s in order[order.index(seat) :]]

    def render(self) -> str | np.ndarray | None:
        """The text observation of the agent to act: printed (``human``) or returned (``ansi``)."""
        if self.render_mode is None:
            return None
        if self.render_mode == "rgb_array":  # the table: cosplay_envs.avalon.render
            return avalon_frame(self._game)
        seat = self._game.current_player
        text = printable(views.render_text(self._game, 0 if seat is None else seat))
        return turns.present(self.render_mode, text)

    def close(self) -> None:
        """Nothing to release; defined because PettingZoo requires it next to ``render``."""


def seat_of(agent: str) -> int:
    """Seat number of a ``player_k`` agent name."""
    return _AGENTS.index(agent)
