"""Diplomacy: a seven-power PettingZoo AEC environment with negotiation.

Adjudication is the ``diplomacy`` engine's (DATC-compliant, AGPLv3, the optional extra
``cosplay[diplomacy]``); this adapter runs the turn structure, validates text actions against
the engine's legal orders, keeps the press, and renders each power's view. Text parsing,
predicates and rendering live in :mod:`cosplay_envs.games.diplomacy_text`; the full env card
is :class:`raw_env`'s docstring and ``docs/envs/diplomacy.md``.
"""

from __future__ import annotations

import importlib
import warnings
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.error import DependencyNotInstalled
from gymnasium.utils import seeding
from pettingzoo import AECEnv
from pettingzoo.utils import wrappers

from cosplay_envs.core import text_space
from cosplay_envs.games import diplomacy_board as board
from cosplay_envs.games import diplomacy_text as dt

__all__ = ["env", "load_engine", "raw_env"]

_INSTALL_HINT = (
    'the Diplomacy env needs the optional engine: pip install "cosplay[diplomacy]" '
    "(the `diplomacy` package, licensed AGPLv3)"
)
#: Longest text observation: a full view is about 6,000 characters, press can add more.
TEXT_LENGTH = 65536
#: Longest text action: a power's orders fit in a few hundred characters.
ACTION_LENGTH = 4096


def load_engine() -> Any:
    """Import the engine, hiding the warnings its import raises on new Pythons.

    ``diplomacy.utils.common`` calls the deprecated ``datetime.utcfromtimestamp`` at import
    and the convoy-path cache is opened without being closed; neither is ours to fix, and
    users asked for warnings-as-errors should not fail on them.
    """
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            warnings.simplefilter("ignore", ResourceWarning)
            return importlib.import_module("diplomacy")
    except ImportError as exc:  # pragma: no cover - exercised only without the extra
        raise DependencyNotInstalled(_INSTALL_HINT) from exc


def env(**kwargs: Any) -> AECEnv:
    """The Diplomacy env wrapped in PettingZoo's order-enforcing wrapper."""
    return wrappers.OrderEnforcingWrapper(raw_env(**kwargs))


class raw_env(AECEnv):  # noqa: N801 - PettingZoo's naming convention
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
    all count); termination when the engine ends the game (solo win or draw) or, for one
    power, when it is eliminated (no units, centres or retreats).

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
    ``cosplay_envs.diplomacy_v0.env(max_phases=20, negotiation_rounds=1, render_mode=None)``.

    ## Version history
    * v0: initial release.
    """

    metadata = {
        "render_modes": ["ansi"],
        "render_fps": 4,
        "name": "diplomacy_v0",
        "is_parallelizable": False,
    }

    def __init__(
        self, max_phases: int = 20, negotiation_rounds: int = 1, render_mode: str | None = None
    ) -> None:
        super().__init__()
        if max_phases < 1 or negotiation_rounds < 0:
            raise ValueError("max_phases must be >= 1 and negotiation_rounds >= 0")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        self._engine = load_engine()
        self.max_phases, self.negotiation_rounds, self.render_mode = (
            max_phases,
            negotiation_rounds,
            render_mode,
        )
        self.possible_agents = list(dt.AGENTS)
        self._game = self._engine.Game()
        board_map = self._game.map
        self._locations = sorted(loc.upper() for loc in board_map.locs)
        self._row = {loc: i for i, loc in enumerate(self._locations)}
        self._scs = sorted(board_map.scs)
        self._homes = {p: sorted(board_map.homes[p]) for p in dt.POWERS}
        self._neighbours = board.province_graph(board_map.loc_abut)
        self._home_rows = {p: [self._row[h] for h in self._homes[p]] for p in dt.POWERS}
        box = spaces.Box(0, 127, (len(self._locations) + 1, board.CHANNELS), np.int8)
        obs_space = spaces.Dict({"observation": box, "text": text_space(TEXT_LENGTH)})
        self.observation_spaces = {a: obs_space for a in self.possible_agents}
        self.action_spaces = {a: text_space(ACTION_LENGTH) for a in self.possible_agents}
        self.np_random, self._seed = seeding.np_random(None)

    def observation_space(self, agent: str) -> spaces.Space:
        """The (cached) observation space of ``agent``."""
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        """The (cached) action space of ``agent``."""
        return self.action_spaces[agent]

    # ------------------------------------------------------------------ reset and scenarios
    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> None:
        """Start a new game, or load ``options["state"]`` (see Scenario format)."""
        # The game has no chance element; the generator exists so seeding is uniform.
        self.np_random, self._seed = seeding.np_random(seed)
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
        self._centre_history = {p: len(self._game.get_centers(p)) for p in dt.POWERS}
        self._begin_phase()
        self._refresh_infos()
        self.agent_selection = (self._queue[0] if self._queue else dt.POWERS[0]).lower()

    def _load_scenario(self, state: Any) -> None:
        """Validate a hand-written scenario and set the engine to it (raises ScenarioError)."""
        phase, tables, done = board.validate_scenario(
            state, self._game.map.is_valid_unit, self._scs, self.max_phases
        )
        self.phases_processed = done
        self._game.set_state({"name": phase, **tables})

    # ------------------------------------------------------------------ the turn structure
    def _begin_phase(self, finished: bool = False) -> None:
        """Read the new phase from the engine (every list sorted) and pick who acts first.

        ``finished`` (the phase cap was reached) skips the legal-order computation, the
        engine's most expensive call, since nobody will order again.
        """
        game = self._game
        self._phase = game.get_current_phase()
        self._messages: list[dict[str, Any]] = []
        self._pending: list[dict[str, Any]] = []
        self._orders: dict[str, list[str]] = {}
        # get_units lists dislodged units as "*F NTH"; those live in ``_retreats``.
        self._units = {p: sorted(u for u in game.get_units(p) if u[0] != "*") for p in dt.POWERS}
        self._centres = {p: sorted(game.get_centers(p)) for p in dt.POWERS}
        self._retreats = {p: sorted(game.get_power(p).retreats) for p in dt.POWERS}
        self._alive = [p for p in dt.POWERS if not game.get_power(p).is_eliminated()]
        self._builds = {p: len(self._centres[p]) - len(self._units[p]) for p in dt.POWERS}
        self._legal: dict[str, dict[str, list[str]]] = {p: {} for p in dt.POWERS}
        self._order_key: dict[str, dict[str, str]] = {p: {} for p in dt.POWERS}
        self._round, self._stage, self._queue = 0, "done", []
        self._threatened = {
            p: board.threatened_homes(
                p, self._units, self._centres, self._homes[p], self._neighbours
            )
            for p in dt.POWERS
        }
        self._facts = {p: self._predicates(p) for p in dt.POWERS}
        self._board_text: str | None = None  # rendered on first use, shared by all powers
        self._orders_text: dict[str, str] = {}
        self._base_board = board.common_board(
            self._row, self._phase, self._units, self._retreats, self._centres, self._scs
        )
        if finished or game.is_game_done:
            return
        possible = game.get_all_possible_orders()
        for power in self._alive:
            at = {dt.unit_location(u): u for u in [*self._units[power], *self._retreats[power]]}
            for loc in sorted(game.get_orderable_locations(power)):
                orders = sorted(possible.get(loc) or [])
                if orders:
                    key = at.get(loc[:3], loc)
                    self._legal[power][key] = orders
                    self._order_key[power].update(dict.fromkeys(orders, key))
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
        before = {p: len(self._centres[p]) for p in dt.POWERS}
        game.process()
        self.phases_processed += 1
        # The latest entries directly: get_phase_history() rebuilds the whole history.
        orders, results = game.order_history.last_value(), game.result_history.last_value()
        self._previous = {
            "phase": self._phase,
            "orders": {p: sorted(orders.get(p) or []) for p in dt.POWERS},
            "results": {u: sorted(str(r) for r in rs) for u, rs in sorted(results.items())},
        }
        self._centre_history = before
        finished = game.is_game_done or self.phases_processed >= self.max_phases
        for agent in self.agents:
            centres = len(game.get_centers(agent.upper()))
            # "+=": a phase where nobody has an order is resolved within the same step.
            self.rewards[agent] += centres / dt.VICTORY_CENTRES
            if game.get_power(agent.upper()).is_eliminated() or game.is_game_done:
                self.terminations[agent] = True
            elif finished:
                self.truncations[agent] = True
        self._begin_phase(finished)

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
        self.rewards = {a: 0.0 for a in self.agents}
        if self._stage == "negotiation":
            sent, rejected = dt.parse_messages(action, power, self._alive, self._round, self._phase)
            self._pending += sent
            delivered = [f"to {m['recipient']}: {m['text']}" for m in sent]
            self._feedback[power] = {"accepted": delivered, "rejected": rejected}
        else:
            accepted, rejected = self._validate_orders(power, action)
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

    def _validate_orders(self, power: str, action: str) -> tuple[list[str], list[dict[str, str]]]:
        """Keep the legal orders of ``action`` (one per unit), with a reason for every drop."""
        keys = self._order_key[power]
        accepted: dict[str, str] = {}
        rejected: list[dict[str, str]] = []
        builds = max(self._builds[power], 0) if self._phase.endswith("A") else None
        for line in dt.order_lines(action):
            if line.upper() == dt.PASS:
                continue
            order = dt.normalise_order(line)
            if order not in keys and dt.plausible_order(order):
                order = self._engine_spelling(power, order)
            key = keys.get(order)
            if key is None:
                rejected.append({"line": line[:80], "reason": self._why_illegal(power, order)})
            elif key in accepted:
                rejected.append({"line": line[:80], "reason": f"{key} already has an order"})
            elif (
                builds is not None
                and order.endswith(" B")
                and builds <= sum(o.endswith(" B") for o in accepted.values())
            ):
                rejected.append({"line": line[:80], "reason": f"only {builds} builds allowed"})
            else:
                accepted[key] = order
        return [accepted[k] for k in sorted(accepted)], rejected

    def _engine_spelling(self, power: str, order: str) -> str:
        """Ask the engine how it would spell ``order`` (aliases such as ``MID`` -> ``MAO``)."""
        game = self._game
        try:
            game.set_orders(power, [order])
            spelled = game.get_orders(power)
        except (IndexError, KeyError, ValueError, AttributeError):
            spelled = []  # the engine's parser chokes on some fragments; those are illegal
        game.clear_orders(power)
        game.error = []
        if isinstance(spelled, dict):
            spelled = list(spelled.values())
        return str(spelled[0]) if len(spelled) == 1 else order

    def _why_illegal(self, power: str, order: str) -> str:
        """A reason a user can act on, naming the unit when the order has one."""
        unit = " ".join(order.split()[:2])
        if not dt.plausible_order(order):
            return "not an order: write e.g. 'A PAR - BUR'"
        for other in dt.POWERS:
            if other != power and unit in self._units[other]:
                return f"{unit} belongs to {other}"
        if unit in self._legal[power]:
            return f"not a legal order for {unit}"
        return f"{power} has no unit or build site {unit} to order"

    # ------------------------------------------------------------------ views
    def _refresh_infos(self, only: list[str] | None = None) -> None:
        """Rebuild the infos of ``only`` (default: every agent) from sorted engine data."""
        acting = self._queue[0] if self._queue else None
        counts = {p: len(self._centres[p]) for p in dt.POWERS}
        if only is None:
            self.infos = {}
        for agent in self.agents if only is None else only:
            power = agent.upper()
            mine = power == acting
            legal = self._legal[power] if mine and self._stage == "orders" else {}
            if mine and self._stage == "negotiation":
                valid = dt.message_templates(power, self._alive)
            else:
                valid = sorted(o for orders in legal.values() for o in orders)
            facts, feedback = self._facts[power], self._feedback[power]
            info: dict[str, Any] = {
                "power": power,
                "phase": self._phase,
                "stage": self._stage if mine else ("done" if self._stage == "done" else "waiting"),
                "round": self._round,
                "acting": mine,
                "valid_actions": valid,
                "legal_orders": legal,
                "predicates": facts,
                "score": counts[power],
                "phases_processed": self.phases_processed,
                "supply_centres": counts,
                "centers": self._centres,
                "units": self._units,
                "threatened_homes": self._threatened[power],
                "eliminated": bool(facts["eliminated"]),
                "accepted": feedback.get("accepted", []),
                "rejected": feedback.get("rejected", []),
            }
            if info["rejected"]:
                info["illegal_reason"] = "; ".join(
                    f"{r['line']!r}: {r['reason']}" for r in info["rejected"][:5]
                )
            self.infos[agent] = info

    def _predicates(self, power: str) -> dict[str, bool | int | str]:
        """The power's predicates (see Predicates), from this phase's sorted board."""
        return board.power_predicates(
            power,
            self._phase,
            self._units,
            self._centres,
            self._homes[power],
            self._centre_history.get(power, 0),
            self._neighbours,
            self._threatened[power],
        )

    def _view(self, power: str) -> dict[str, Any]:
        """The plain-dict view the text renderer needs."""
        info = self.infos.get(power.lower(), {})
        owned = {c for cs in self._centres.values() for c in cs}
        done = self._stage == "done" or not self._facts[power]["phase_type"]
        return {
            "power": power,
            "phase": self._phase,
            "phase_long": self._phase if done else self._game.map.phase_long(self._phase),
            "phase_index": min(self.phases_processed, self.max_phases - 1),
            "max_phases": self.max_phases,
            "stage": info.get("stage", "done"),
            "round": self._round,
            "rounds": self.negotiation_rounds,
            "centres": self._centres,
            "units": self._units,
            "neutral_centres": [c for c in self._scs if c not in owned],
            "legal_orders": self._legal[power],
            "builds": self._builds[power],
            "messages": dt.visible_messages(self._messages, power),
            "previous": self._previous,
            "predicates": self._facts[power],
        }

    def _board(self, power: str) -> np.ndarray:
        """The numeric observation of ``power`` (see Observation)."""
        stage = self.infos.get(power.lower(), {}).get("stage")
        return board.player_board(
            self._base_board,
            power,
            self._home_rows[power],
            {"negotiation": 0, "orders": 1}.get(stage, 2),
            self._round,
            self.phases_processed,
        )

    def _text(self, power: str) -> str:
        """``power``'s text view; the shared board part is rendered once per phase."""
        view = self._view(power)
        if self._board_text is None:
            self._board_text = dt.render_board(view)
        if power not in self._orders_text:
            self._orders_text[power] = dt.render_orders(self._legal[power])
        text = dt.render_view(view, self._board_text, self._orders_text[power])
        return dt.clean_text(text, TEXT_LENGTH)

    def observe(self, agent: str) -> dict[str, Any]:
        """``agent``'s numeric board and text view."""
        power = agent.upper()
        return {"observation": self._board(power), "text": self._text(power)}

    def render(self) -> str | None:
        """The selected agent's text view (``render_mode="ansi"``)."""
        if self.render_mode is None:
            warnings.warn(
                "render() called without render_mode; pass render_mode='ansi'", stacklevel=2
            )
            return None
        agent = self.agent_selection if self.agents else self.possible_agents[0]
        return self._text(agent.upper())

    def close(self) -> None:
        """Nothing to release: the engine holds no external resources."""
