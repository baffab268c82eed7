"""Diplomacy: a seven-power PettingZoo AEC environment with negotiation.

Adjudication is the ``diplomacy`` engine's (DATC-compliant, AGPLv3, the optional extra
``cosplay[diplomacy]``); this adapter runs the turn structure, keeps the press and renders
each power's view. Engine reading and order checking: :mod:`cosplay_envs.diplomacy.rules`;
text: :mod:`~cosplay_envs.diplomacy.text`; predicates and the numeric board:
:mod:`~cosplay_envs.diplomacy.board`; what each power sees (infos, views, ``render``):
:mod:`cosplay_envs.diplomacy.views`; the drawn map: :mod:`cosplay_envs.diplomacy.render`.
The env card is :class:`raw_env`'s docstring.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import AECEnv, ParallelEnv

from cosplay_envs import parallel as turns
from cosplay_envs.core import (
    AEC_STATE_FIELDS,
    apply_state,
    capture_state,
    check_snapshot,
    rng_from_state,
    rng_state,
    text_space,
)
from cosplay_envs.diplomacy import board
from cosplay_envs.diplomacy import rules as de
from cosplay_envs.diplomacy import text as dt
from cosplay_envs.diplomacy.loader import load_engine
from cosplay_envs.diplomacy.rules import DiplomacySnapshot, copy_game
from cosplay_envs.diplomacy.views import ACTION_LENGTH, TEXT_LENGTH, PowerViews
from cosplay_envs.wrappers import OrderEnforcing

__all__ = [
    "ACTION_LENGTH",
    "TEXT_LENGTH",
    "DiplomacySnapshot",
    "env",
    "load_engine",
    "parallel_env",
    "raw_env",
]

#: What a snapshot deep-copies besides the engine game: AEC bookkeeping, turn and phase data.
_SNAPSHOT_FIELDS = (
    *AEC_STATE_FIELDS, "_reset_seed", "phases_processed", "_feedback", "_previous",
    "_centre_history", "_snapshot", "_phase", "_units", "_centres", "_retreats", "_alive",
    "_builds", "_legal", "_messages", "_pending", "_orders", "_round", "_stage", "_queue",
    "_counts", "_facts", "_threatened", "_cache", "_base_board",
)  # fmt: skip


def env(**kwargs: Any) -> AECEnv:
    """The Diplomacy env wrapped in PettingZoo's order-enforcing wrapper."""
    return OrderEnforcing(raw_env(**kwargs))


def parallel_env(**kwargs: Any) -> ParallelEnv:
    """Diplomacy as a ``ParallelEnv``: a press round or a phase's orders per step."""
    return turns.ParallelTurnEnv(raw_env(**kwargs))


class raw_env(PowerViews, AECEnv):  # noqa: N801 - PettingZoo's naming convention
    """Seven-power Diplomacy on the standard map, with press.

    ## Description
    The classic board game, adjudicated by the DATC-compliant ``diplomacy`` engine. One agent
    per power (``austria`` ... ``turkey``) issues the whole power's orders each phase. Movement
    phases open with ``negotiation_rounds`` rounds of press; retreat and adjustment phases take
    orders only, and only from powers that have something to order.

    ## Observation
    ``Dict(observation=Box(0, 127, (83, 8), int8), text=Text)``. Rows 0..81 are the engine's
    locations in sorted order (coasts such as ``STP/SC`` have rows of their own); channels:
    unit owner (0 none, 1..7 = AUSTRIA..TURKEY), unit type (0 none, 1 army, 2 fleet),
    dislodged-unit owner, dislodged-unit type, supply-centre owner (0 none), is a supply
    centre, is the observer's home centre, is the observer's unit. Row 82 is meta: season
    (0 spring, 1 fall, 2 winter), phase type (0 M, 1 R, 2 A), year - 1901 (capped at 127),
    stage (0 negotiation, 1 orders, 2 waiting), observer index 1..7, negotiation round, and
    processed phases. ``text`` is the power's full view (see Text format).

    ## Actions
    ``Text``. Orders turn: one order per line (``;`` also separates), in any spelling the
    engine normalises (``a par - bur``, ``A PAR->BUR``, ``F BRE - MID``, ``army paris
    supports...``). Each is checked against the engine's legal orders for the power's units;
    invalid, foreign or duplicate orders are dropped and reported in ``info``; units left
    without an order hold (in adjustments: builds are waived and owed disbands are chosen by
    the engine). Negotiation turn: one message per line, ``to FRANCE: text`` (private: only
    sender and recipient see it) or ``to ALL: text`` (global); ``PASS`` or ``""`` sends
    nothing. Messages of a round are delivered together when the round ends.

    ## Rewards
    After every processed phase each surviving power gets ``centres / 18`` (the paper's).

    ## Episode end
    Truncation after ``max_phases`` processed phases (movement, retreat and adjustment phases
    all count) or, with ``max_cycles``, after that many cycles (a round of press or a phase's
    orders: one step of ``parallel_env()``); termination when the engine ends the game (solo
    win or draw) or, for one power, when it is eliminated (no units, centres or retreats).

    ## Info
    ``power``, ``valid_actions`` (orders turn: sorted flat list of legal orders; negotiation turn:
    ``PASS``, ``to ALL: <message>`` and ``to POWER: <message>`` per live power; off-turn:
    empty), ``legal_orders`` (orders turn: unit or build site -> sorted legal orders),
    ``predicates``, ``score`` (centres held), ``phase``, ``stage``, ``round``, ``acting``,
    ``phases_processed``, ``supply_centres`` (power -> count), ``centers`` and ``units``
    (power -> sorted list), ``threatened_homes``, ``eliminated``, ``accepted`` and
    ``rejected`` (``{"line", "reason"}``) from the power's last action, and
    ``illegal_reason`` when its last action had a rejected line.

    ## Predicates
    ``centres``, ``centre_change``, ``units``, ``fleets``, ``armies``, ``home_centres_held``,
    ``home_centres_lost``, ``threatened_home_centres``, ``enemy_units_adjacent``,
    ``neighbour_powers``, ``strongest_neighbour``, ``strongest_neighbour_centres``,
    ``builds_pending``, ``disbands_pending``, ``is_leader``, ``eliminated``, ``solo_win``,
    plus ``phase_type`` (M/R/A), ``season`` and ``year``.

    ## Text format
    See ``docs/envs/diplomacy.md`` for a full example; it starts::

        Diplomacy (standard map). You are FRANCE. Phase S1901M (SPRING 1901 MOVEMENT), ...
        Supply centres (18 win; reward each phase = your centres / 18):
          AUSTRIA   3: BUD  TRI  VIE

    ## Scenario format
    ``reset(options={"state": {"phase": "F1901M", "units": {"FRANCE": ["A BUR"]},
    "centers": {"FRANCE": ["PAR"]}, "phases_processed": 0}})``. ``phase`` is a movement
    (``S``/``F`` ... ``M``) or adjustment (``W`` ... ``A``) phase; powers not listed have no
    units or centres; ``phases_processed`` (optional) counts towards ``max_phases``.

    ## Arguments
    ``cosplay_envs.diplomacy_v0.env(max_phases=20, negotiation_rounds=1, render_mode=None,
    max_cycles=None)``. ``render()`` returns (``ansi``) or prints (``human``) the acting
    power's text view; ``"rgb_array"`` returns a ``(656, 768, 3)`` ``uint8`` map of the board
    (:mod:`cosplay_envs.diplomacy.render`): the provinces, supply centres in their owners'
    colours, every unit (army square, fleet triangle; dislodged ones outlined in red) and
    the phase. ``parallel_env()`` takes the same.

    ## Snapshots
    ``snapshot()`` returns a frozen ``DiplomacySnapshot`` (a copy of the engine game, deep
    copies of the AEC bookkeeping and of the phase data: press, orders given, whose turn);
    ``restore(snap)`` puts the env back, so ``last()`` and ``observe()`` give what they gave
    then (it returns ``None``, as ``reset`` does). Each takes a few ms (copying the engine's
    history). One snapshot restores any number of times; a snapshot of another game, or of an
    env with other ``max_phases``, ``negotiation_rounds`` or ``max_cycles``, raises
    ``ScenarioError``.

    ## Version history
    * v0: initial release.
    """

    metadata = {
        "render_modes": ["human", "ansi", "rgb_array"],
        "render_fps": 4,
        "name": "diplomacy_v0",
        "is_parallelizable": False,  # not by aec_to_parallel: see parallel_env()
    }

    def __init__(
        self,
        max_phases: int = 20,
        negotiation_rounds: int = 1,
        render_mode: str | None = None,
        max_cycles: int | None = None,
    ) -> None:
        super().__init__()
        if max_phases < 1 or negotiation_rounds < 0:
            raise ValueError("max_phases must be >= 1 and negotiation_rounds >= 0")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        self._engine = load_engine()
        self.max_phases, self.negotiation_rounds = max_phases, negotiation_rounds
        self.max_cycles = turns.check_max_cycles(max_cycles)
        self.render_mode = render_mode
        self.possible_agents = list(dt.AGENTS)
        self._game = self._engine.Game()
        board_map = self._game.map
        self._locations = sorted(loc.upper() for loc in board_map.locs)
        self._row = {loc: i for i, loc in enumerate(self._locations)}
        self._scs = sorted(board_map.scs)
        self._homes = {p: sorted(board_map.homes[p]) for p in dt.POWERS}
        self._bits = board.province_bits(board.province_graph(board_map.loc_abut))
        self._home_rows = {p: [self._row[h] for h in self._homes[p]] for p in dt.POWERS}
        box = spaces.Box(0, 127, (len(self._locations) + 1, board.CHANNELS), np.int8)
        obs_space = spaces.Dict({"observation": box, "text": text_space(TEXT_LENGTH)})
        self.observation_spaces = {a: obs_space for a in self.possible_agents}
        self.action_spaces = {a: text_space(ACTION_LENGTH) for a in self.possible_agents}
        self._np_random: np.random.Generator | None = None
        self._reset_seed: int | None = None

    @property
    def np_random(self) -> np.random.Generator:
        """The env's generator, seeded by the last ``reset(seed=...)``.

        The game has no chance element, so nothing here draws from it; it exists so that
        seeding works as everywhere else, and is made on first use, since making one costs
        more than a whole phase.
        """
        if self._np_random is None:
            self._np_random, _ = seeding.np_random(self._reset_seed)
        return self._np_random

    @np_random.setter
    def np_random(self, generator: np.random.Generator) -> None:
        self._np_random = generator

    def observation_space(self, agent: str) -> spaces.Space:
        """The (cached) observation space of ``agent``."""
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        """The (cached) action space of ``agent``."""
        return self.action_spaces[agent]

    # ------------------------------------------------------------------ reset and scenarios
    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> None:
        """Start a new game, or load ``options["state"]`` (see Scenario format)."""
        self._np_random, self._reset_seed = None, seed  # made on first use: see np_random
        self._game = self._engine.Game()
        self.phases_processed = 0
        state = (options or {}).get("state")
        if state is not None:
            self._load_scenario(state)
        self.agents = list(self.possible_agents)
        self.rewards = {a: 0.0 for a in self.agents}
        self._cumulative_rewards = {a: 0.0 for a in self.agents}
        self.terminations = {a: False for a in self.agents}
        self.truncations = {a: False for a in self.agents}
        self._feedback: dict[str, dict[str, Any]] = {p: {} for p in dt.POWERS}
        self._previous: dict[str, Any] | None = None
        self._cycles = turns.CycleCount()
        powers = self._game.powers
        self._centre_history = {p: len(powers[p].centers) for p in dt.POWERS}
        self._begin_phase()
        # A loaded adjustment phase with nothing to order is resolved inside _begin_phase;
        # the episode then starts after it, and AEC episodes start with zero rewards.
        self.rewards = {a: 0.0 for a in self.agents}
        self._refresh_infos()
        self.agent_selection = (self._queue[0] if self._queue else dt.POWERS[0]).lower()

    def _load_scenario(self, state: Any) -> None:
        """Validate a hand-written scenario and set the engine to it (raises ScenarioError)."""
        phase, tables, done = board.validate_scenario(
            state, self._game.map.is_valid_unit, self._scs, self.max_phases
        )
        self.phases_processed = done
        self._game.set_state({"name": phase, **tables})

    # ------------------------------------------------------------------ snapshots
    def snapshot(self) -> DiplomacySnapshot:
        """Everything that decides the rest of the game, for :meth:`restore`."""
        if not hasattr(self, "_stage"):
            raise RuntimeError("call reset() before snapshot(): there is no game to capture")
        rng = None if self._np_random is None else rng_state(self._np_random)
        state = capture_state(self, _SNAPSHOT_FIELDS)
        return DiplomacySnapshot(copy_game(self._game), state, rng, tuple(self._config().items()))

    def restore(self, snapshot: DiplomacySnapshot) -> None:
        """Go back to ``snapshot`` (PettingZoo style: returns ``None``, read ``last()``)."""
        check_snapshot(snapshot, DiplomacySnapshot, self, self._config())
        self._game = copy_game(snapshot.game)
        apply_state(self, snapshot.state)
        self._np_random = None if snapshot.rng is None else rng_from_state(snapshot.rng)

    def _config(self) -> dict[str, Any]:
        """The constructor arguments a snapshot must share with the env it is restored into."""
        phases, rounds, cycles = self.max_phases, self.negotiation_rounds, self.max_cycles
        return {"max_phases": phases, "negotiation_rounds": rounds, "max_cycles": cycles}

    # ------------------------------------------------------------------ the turn structure
    def _begin_phase(self, finished: bool = False) -> None:
        """Read the new phase from the engine (every list sorted) and pick who acts first.

        ``finished`` (the phase cap was reached) skips the legal-order computation, the
        engine's most expensive call, since nobody will order again. Everything an observer
        needs that is fixed for the phase is computed here once, or on first use and kept
        until the next phase (the ``_cache`` dict), so stepping through seven powers does
        not repeat it.
        """
        self._snapshot = snap = de.read_phase(self._game, with_orders=not finished)
        self._phase, self._units, self._centres = snap.phase, snap.units, snap.centres
        self._retreats, self._alive, self._builds = snap.retreats, snap.alive, snap.builds
        self._legal = snap.legal
        self._messages: list[dict[str, Any]] = []
        self._pending: list[dict[str, Any]] = []
        self._orders: dict[str, list[str]] = {}
        self._round, self._stage, self._queue = 0, "done", []
        self._counts = {p: len(self._centres[p]) for p in dt.POWERS}
        self._facts, self._threatened = board.phase_facts(
            self._phase, self._units, self._centres, self._homes, self._centre_history,
            self._bits,
        )  # fmt: skip
        self._cache: dict[Any, Any] = {}
        self._base_board = board.common_board(
            self._row, self._phase, self._units, self._retreats, self._centres, self._scs
        )
        if finished or self._game.is_game_done:
            return
        if self._phase.endswith("M") and self.negotiation_rounds and len(self._alive) > 1:
            self._stage, self._round, self._queue = "negotiation", 1, list(self._alive)
        else:
            self._start_orders()

    def _start_orders(self) -> None:
        """Move to the orders turn; with nobody to order, resolve the phase at once."""
        self._stage = "orders"
        self._queue = [p for p in self._alive if self._legal[p]]
        if not self._queue:
            self._resolve()

    def _resolve(self) -> None:
        """Hand every power's orders to the engine, process the phase, pay the rewards."""
        game = self._game
        for power in sorted(self._orders):
            game.set_orders(power, self._orders[power])
        before = dict(self._counts)
        processed = game.process()
        self.phases_processed += 1
        self._previous = de.previous_phase(processed)
        self._centre_history = before
        finished = game.is_game_done or self.phases_processed >= self.max_phases
        for agent in self.agents:
            power = game.powers[agent.upper()]
            # "+=": a phase where nobody has an order is resolved within the same step.
            self.rewards[agent] += len(power.centers) / dt.VICTORY_CENTRES
            if not (power.units or power.centers or power.retreats) or game.is_game_done:
                self.terminations[agent] = True
            elif finished:
                self.truncations[agent] = True
        self._begin_phase(finished)

    @turns.count_cycles
    def step(self, action: Any) -> None:
        """Take the selected power's messages or orders; resolve when the turn is complete."""
        agent = self.agent_selection
        if self.terminations[agent] or self.truncations[agent]:
            self._was_dead_step(action)
            return
        if not isinstance(action, str):
            raise ValueError(
                f"action must be a str (orders or messages), got {type(action).__name__}"
            )
        power = agent.upper()
        self._cumulative_rewards[agent] = 0.0
        self.rewards = dict.fromkeys(self.agents, 0.0)
        if self._stage == "negotiation":
            sent, rejected = dt.parse_messages(action, power, self._alive, self._round, self._phase)
            self._pending += sent
            delivered = [f"to {m['recipient']}: {m['text']}" for m in sent]
            self._feedback[power] = {"accepted": delivered, "rejected": rejected}
        else:
            accepted, rejected = de.validate_orders(self._game, self._snapshot, power, action)
            self._orders[power] = accepted
            self._feedback[power] = {"accepted": accepted, "rejected": rejected}
        self._queue.pop(0)
        if self._queue:  # same round: only the mover's and the next mover's infos change
            self._refresh_infos([agent, self._queue[0].lower()])
        else:
            self._advance()
            self._refresh_infos()
        self.agent_selection = self._queue[0] if self._queue else self.agents[0]
        self.agent_selection = self.agent_selection.lower()
        self._deads_step_first()
        self._accumulate_rewards()

    def _advance(self) -> None:
        """The last power of a round or turn has acted: deliver press or resolve orders."""
        if self._stage == "negotiation":
            self._messages += self._pending
            self._pending = []
            if self._round < self.negotiation_rounds:
                self._round += 1
                self._queue = list(self._alive)
                return
            self._start_orders()
        else:
            self._resolve()

    def acting_agents(self) -> list[str]:
        """Who acts in the press round or orders turn now (the turn's queue), in AEC order."""
        return [power.lower() for power in self._queue]
