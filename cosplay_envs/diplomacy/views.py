"""What each Diplomacy power sees: infos, text views, numeric boards and the rendered frame.

Split from :mod:`cosplay_envs.diplomacy.env`, which runs the turn structure; this mixin reads
the phase data that ``raw_env._begin_phase`` stores on the env (``_phase``, ``_units``,
``_centres``, ``_legal``, ``_facts``, ...) and never changes the game. It keeps nothing of
its own: what it draws once a phase (texts, the map) goes in the env's per-phase ``_cache``,
which snapshots copy with the rest.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from cosplay_envs import parallel as turns
from cosplay_envs.diplomacy import board
from cosplay_envs.diplomacy import rules as de
from cosplay_envs.diplomacy import text as dt
from cosplay_envs.diplomacy.render import diplomacy_frame

__all__ = ["ACTION_LENGTH", "PowerViews", "TEXT_LENGTH"]

#: Longest text observation: a full view is about 6,000 characters, press can add more.
TEXT_LENGTH = 65536
#: Longest text action: a power's orders fit in a few hundred characters.
ACTION_LENGTH = 4096
_STAGE_CODE = {"negotiation": 0, "orders": 1}


class PowerViews:
    """The observer side of :class:`~cosplay_envs.diplomacy.env.raw_env` (a mixin)."""

    render_mode: str | None

    def _refresh_infos(self, only: list[str] | None = None) -> None:
        """Rebuild the infos of ``only`` (default: every agent) from sorted engine data."""
        acting = self._queue[0] if self._queue else None
        counts = self._counts
        if only is None:
            self.infos = {}
        for agent in self.agents if only is None else only:
            power = agent.upper()
            mine = power == acting
            legal = self._legal[power] if mine and self._stage == "orders" else {}
            if mine and self._stage == "negotiation":
                valid = dt.message_templates(power, self._alive)
            elif legal:  # a power's acting info is built once per phase: no cache needed
                valid = de.flat_orders(legal)
            else:
                valid = []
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

    def _board_text(self) -> str:
        """The text every power shares this phase: centres, units, the previous phase.

        Every word in it is the engine's (map names, unit types, result codes; scenarios
        are held to the map by ``validate_scenario``), so it is printable as rendered.
        """
        text = dt.shared_board(self._centres, self._units, self._scs, self._previous)
        return text[:TEXT_LENGTH]

    def _text(self, power: str) -> str:
        """``power``'s text view, assembled from parts rendered (and cleaned) once per phase.

        Every part is printable already: the per-phase parts are the engine's words or
        cleaned when rendered, message bodies are cleaned when parsed, so only the length
        cap is applied here.
        """
        cache = self._cache
        long_name = cache.get("phase_long")
        if long_name is None:
            long_name = cache["phase_long"] = de.phase_long(self._game, self._phase, self._stage)
        board_text = cache.get("board_text")
        if board_text is None:
            board_text = cache["board_text"] = self._board_text()
        orders = cache.get(("orders", power))
        if orders is None:
            orders = cache[("orders", power)] = dt.render_orders(self._legal[power])
        view = {
            "power": power,
            "phase": self._phase,
            "phase_long": long_name,
            "phase_index": min(self.phases_processed, self.max_phases - 1),
            "max_phases": self.max_phases,
            "stage": self.infos.get(power.lower(), {}).get("stage", "done"),
            "round": self._round,
            "rounds": self.negotiation_rounds,
            "builds": self._builds[power],
            "messages": dt.visible_messages(self._messages, power),
            "predicates": self._facts[power],
        }
        return dt.render_view(view, board_text, orders)[:TEXT_LENGTH]

    def _board(self, power: str) -> np.ndarray:
        """The numeric observation of ``power`` (see Observation), a fresh copy each call."""
        stage = _STAGE_CODE.get(self.infos.get(power.lower(), {}).get("stage"), 2)
        unit_rows = [self._row[u[2:]] for u in self._units[power]]
        return board.player_board(
            self._base_board, power, unit_rows, self._home_rows[power], stage, self._round,
            self.phases_processed,
        )  # fmt: skip

    def observe(self, agent: str) -> dict[str, Any]:
        """``agent``'s numeric board and text view."""
        power = agent.upper()
        return {"observation": self._board(power), "text": self._text(power)}

    def render(self) -> str | np.ndarray | None:
        """The acting power's text view (``ansi``, ``human``) or the map (``rgb_array``).

        The map (:func:`~cosplay_envs.diplomacy.render.diplomacy_frame`) shows only the
        board, which changes once a phase: it is drawn once per phase and each call returns
        a copy, so a caller may draw on it.
        """
        if self.render_mode is None:
            warnings.warn(
                "render() called without render_mode; pass render_mode='ansi', 'human' or "
                "'rgb_array'",
                stacklevel=2,
            )
            return None
        if self.render_mode == "rgb_array":
            frame = self._cache.get("frame")
            if frame is None:
                frame = self._cache["frame"] = diplomacy_frame(
                    self._phase, self._units, self._centres, self._retreats, self._scs
                )
            return frame.copy()
        agent = self.agent_selection if self.agents else self.possible_agents[0]
        return turns.present(self.render_mode, self._text(agent.upper()))

    def close(self) -> None:
        """Nothing to release: the engine holds no external resources."""
