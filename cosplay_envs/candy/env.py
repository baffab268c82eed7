"""Gymnasium adapter for Candy Crush (``cosplay/Candy-v0``).

The rules live in :mod:`cosplay_envs.candy.rules` (the action numbering in
:mod:`cosplay_envs.candy.actions`); what the player is shown, the predicates and the
text, is :mod:`cosplay_envs.candy.text`. This module maps them onto Gymnasium's API:
spaces, reset and scenarios, step and the illegal-action rule, snapshots, rendering and the
env card.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from cosplay_envs import core
from cosplay_envs.candy import rules as candy
from cosplay_envs.candy import text as view
from cosplay_envs.candy.render import candy_frame
from cosplay_envs.illegal import IllegalActionRule
from cosplay_envs.render import check_render_mode
from cosplay_envs.scenario import check_fields, scenario_int

__all__ = ["CandyCrushEnv", "CandySnapshot"]


@dataclass(frozen=True, eq=False)
class CandySnapshot:
    """A Candy Crush game in progress, from :meth:`CandyCrushEnv.snapshot`.

    Arrays are read-only copies, so the snapshot cannot change after it is taken (and ``==``
    is identity: compare fields with ``np.array_equal``).

    Attributes:
        board: the ``(8, 8)`` colour indices.
        counts: candies each action would clear now (the action mask's source).
        moves_left, moves_used, score, eliminated, reshuffles: the counters.
        last: the last move played (its board and counts are ``board`` and ``counts``), or
            ``None`` before the first move.
        illegal_reason: the last step's ``info["illegal_reason"]``, or ``None``.
        rng: the generator's state (:func:`~cosplay_envs.core.rng_state`): the refills.
        rng_seed: the env's ``np_random_seed``.
        config: ``(("moves", n), ("scoring", s))`` of the env it came from.
    """

    board: np.ndarray
    counts: np.ndarray
    moves_left: int
    moves_used: int
    score: int
    eliminated: int
    reshuffles: int
    last: candy.Move | None
    illegal_reason: str | None
    rng: dict[str, Any]
    rng_seed: int | None
    config: tuple[tuple[str, Any], ...]


class CandyCrushEnv(gym.Env[dict[str, Any], int]):
    """Candy Crush: swap adjacent candies on an 8x8 board to make lines of three or more.

    ## Description
    The match-3 game of lmgame-bench and the COS-PLAY paper: 8x8 board, 4 colours, no special
    candies, a fixed budget of moves (50). A move swaps two orthogonally adjacent candies. If
    the swap makes a line (three or more equal colours in a row or column), every line on the
    board is cleared at once, the candies above fall down, new candies drop in from the top,
    and any new lines clear in the next *wave*, until the board is stable. A swap that makes
    no line is undone but still uses a move. A board with no matching swap left is
    reshuffled (same candies, rearranged; unscored).

    Cascade rule (chosen): each wave clears **all** lines present simultaneously (a candy on
    two crossing lines counts once), then gravity, then refill of the empty cells in row-major
    order from the env's generator. lmgame-bench instead clears the lowest line first per
    pass; simultaneous clearing is order-independent and is how the original game plays.

    ## Observation
    `Dict(observation=Box(0, 3, (8, 8), int8), text=Text, action_mask=Box(0, 1, (112,), int8))`.
    `observation[r, c]` is the colour index (0 R red, 1 G green, 2 B blue, 3 Y yellow), row 0 at
    the top. `action_mask` marks the *matching swaps* (swaps that clear something now).

    ## Actions
    `Discrete(112)`: one id per swap of two adjacent cells, in lmgame-bench's numbering (stated
    in the env card, `docs/envs/candy.md`, "Action numbering"; computed by
    `cosplay_envs.candy.actions.swap_cells` and `action_id`). Action names in
    `info["valid_actions"]` are written `((r1,c1),(r2,c2))`.
    A masked (non-matching) id is still a real move: it uses a move, scores 0, leaves the
    board unchanged and sets `info["illegal_reason"]`. An id outside 0-111 raises ValueError.
    With `illegal_action="penalty"` its reward is `illegal_penalty` (default -1.0) instead of
    0; `"terminate"` also ends the episode (`cosplay_envs.illegal`). Unmasked PPO/DQN need one
    of the two, or an action mask.

    ## Rewards
    `scoring="eliminated"` (default, lmgame-bench): candies cleared by the move, summed over
    every cascade wave (a 3-line is 3, a 4-line 4, an L or T of 5 is 5). `scoring="saga"`: per
    match group (lines sharing a cell) 60 for 3, 120 for 4, 200 for 5, +60 per further candy,
    times the wave number (1 for the swap's own matches, 2 for the first cascade, ...).
    Reshuffles score nothing.

    ## Episode end
    Terminates when the moves run out (`moves`, 50 by default). There is no truncation of its
    own. Steps after the end are no-ops (reward 0, `illegal_reason` set).

    ## Info
    `valid_actions` (names of the matching swaps), `predicates`, `score` (cumulative, in the
    chosen scoring), `eliminated` (candies cleared so far: lmgame-bench's score),
    `moves_left`, `moves_used`, `matching_swaps` (how many), `best_clear` (most candies one
    swap clears at once), `last_eliminated`, `last_waves`, `wave_eliminated` (per wave of the
    last move), `last_reward`, `reshuffles` (so far), `illegal_reason` (only after a no-op).

    ## Predicates
    `matching_swaps_available` (bool), `matching_swaps` (int), `matching_swaps_bucket`
    (`"none"`, `"few"` 1-3, `"some"` 4-9, `"many"` 10+: the count changes nearly every move,
    the bucket only when the board opens up or closes down), `best_clear` (int),
    `big_match_available` (a swap clears 4 or more at once), `moves_left_bucket`
    (`"many"` > 20, `"some"` 6-20, `"few"` 1-5, `"none"`), `last_move_matched`,
    `last_move_cascaded` (the last move had 2+ waves), `dominant_colour` (letter of the most
    common colour, lowest index on ties).

    ## Text format
    The board with row and column indices, score, moves left, the last move, and every
    matching swap with its id and how many candies it clears at once. Example
    (`reset(seed=0)`)::

        Candy Crush 8x8, 4 colours. Score: 0  Moves left: 50  Moves used: 0
        Colours: R=red G=green B=blue Y=yellow
            0 1 2 3 4 5 6 7
          0 Y B B R G R R G
          ...
        Last move: none yet
        Matching swaps (29), as id ((r1,c1),(r2,c2)) -> candies cleared at once:
          9 ((1,1),(2,1)) -> 3
          ...

    See `docs/envs/candy.md` for a complete example.

    ## Scenario format
    `reset(options={"state": {"board": 8x8 list of colour indices 0-3, "moves_left": int >= 1,
    "score": int >= 0 (optional, default 0)}})`. The board must have no line (ScenarioError
    otherwise); a deadlocked scenario board is reshuffled at reset (`info["reshuffles"] == 1`).
    A malformed field, a missing required one or an unknown one (a misspelt `score` would
    otherwise be silently dropped) raises `cosplay_envs.core.ScenarioError` naming it.

    ## Arguments
    `gym.make("cosplay/Candy-v0", moves=50, scoring="eliminated", text=True,
    render_mode="ansi")`. `text=False` leaves the text observation empty (for throughput);
    `render()` still returns it. `illegal_action="noop"|"penalty"|"terminate"`,
    `illegal_penalty=-1.0`: what a masked move costs (above).

    ## Snapshots
    `snapshot()` returns a frozen `CandySnapshot` (board, counters, last move, the generator's
    state); `restore(snap)` puts the env back and returns the `(observation, info)` it had
    then, so the same swaps bring the same refills. One snapshot restores any number of
    times. A snapshot of another game, or of an env with other `moves` or `scoring`, raises
    `ScenarioError`. Through `gym.make` use `cosplay_envs.core.snapshot_env` / `restore_env`.

    ## Version history
    * v0: initial version.
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    def __init__(
        self,
        render_mode: str | None = None,
        moves: int = 50,
        scoring: str = "eliminated",
        text: bool = True,
        illegal_action: str = "noop",
        illegal_penalty: float = -1.0,
    ) -> None:
        check_render_mode(render_mode, self.metadata["render_modes"])
        if isinstance(moves, bool) or not isinstance(moves, int) or moves < 1:
            raise ValueError(f"moves must be a positive integer, got {moves!r}")
        if scoring not in candy.SCORINGS:
            raise ValueError(f"scoring must be one of {candy.SCORINGS}, got {scoring!r}")
        self.render_mode = render_mode
        self.moves = moves
        self.scoring = scoring
        self.text = text
        self.illegal_rule = IllegalActionRule(illegal_action, illegal_penalty)
        board_space = spaces.Box(0, candy.N_COLOURS - 1, (candy.ROWS, candy.COLS), np.int8)
        self.observation_space = core.discrete_observation_space(board_space, candy.N_ACTIONS)
        self.action_space = spaces.Discrete(candy.N_ACTIONS)
        self._board = np.zeros((candy.ROWS, candy.COLS), dtype=np.int64)
        self._counts = np.zeros(candy.N_ACTIONS, dtype=np.int64)
        self._moves_left = moves
        self._moves_used = 0
        self._score = 0
        self._eliminated = 0
        self._reshuffles = 0
        self._last: candy.Move | None = None
        self._illegal_reason: str | None = None
        self._started = False

    # ----------------------------------------------------------------- gym API

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Start a game: a random start board, or the scenario in ``options["state"]``."""
        super().reset(seed=seed)
        state = (options or {}).get("state")
        self._score = 0
        self._eliminated = 0
        self._reshuffles = 0
        self._last = None
        self._illegal_reason = None
        self._started = True
        self._moves_left = self.moves
        self._moves_used = 0
        if state is None:
            self._set_board(candy.random_board(self.np_random))
        else:
            self._load(state)
        return self._observation(), self._info()

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        """Play one swap; see the class docstring for rewards and masked actions."""
        index = core.action_index(action, candy.N_ACTIONS)
        if self._moves_left <= 0:
            self._illegal_reason = "game over: no moves left; call reset()"
            info = self._info()
            reward, _ = self.illegal_rule.apply(0.0, True, info)
            return self._observation(), reward, True, False, info
        move = candy.play(
            self._board,
            index,
            self.np_random,
            self.scoring,
            reshuffle_deadlock=self._moves_left > 1,
        )
        self._moves_left -= 1
        self._moves_used += 1
        self._score += move.cascade.points
        self._eliminated += move.cascade.eliminated
        self._reshuffles += int(move.reshuffled)
        self._last = move
        self._board, self._counts = move.board, move.clear_counts
        self._illegal_reason = (
            None
            if move.matched
            else f"swap {candy.action_name(index)} makes no line: candies swapped back, "
            "one move used, no score"
        )
        info = self._info()
        reward, terminated = self.illegal_rule.apply(
            float(move.cascade.points), self._moves_left == 0, info
        )
        return self._observation(), reward, terminated, False, info

    def snapshot(self) -> CandySnapshot:
        """Everything that decides the rest of the episode, for :meth:`restore`."""
        if not self._started:
            raise RuntimeError("call reset() before snapshot(): there is no game to capture")
        board, counts = core.frozen_array(self._board), core.frozen_array(self._counts)
        return CandySnapshot(
            board,
            counts,
            self._moves_left,
            self._moves_used,
            self._score,
            self._eliminated,
            self._reshuffles,
            _with_arrays(self._last, board, counts),
            self._illegal_reason,
            core.rng_state(self.np_random),
            self._np_random_seed,
            tuple(self._config().items()),
        )

    def restore(self, snapshot: CandySnapshot) -> tuple[dict[str, Any], dict[str, Any]]:
        """Go back to ``snapshot``; returns the ``(observation, info)`` the env had then."""
        core.check_snapshot(snapshot, CandySnapshot, self, self._config())
        core.set_np_random(self, snapshot.rng, snapshot.rng_seed)
        self._board, self._counts = snapshot.board.copy(), snapshot.counts.copy()
        self._last = _with_arrays(snapshot.last, self._board, self._counts)
        self._moves_left, self._moves_used = snapshot.moves_left, snapshot.moves_used
        self._score, self._eliminated = snapshot.score, snapshot.eliminated
        self._reshuffles = snapshot.reshuffles
        self._illegal_reason = snapshot.illegal_reason
        self._started = True
        return self._observation(), self._info()

    def _config(self) -> dict[str, Any]:
        """The constructor arguments a snapshot must share with the env it is restored into."""
        return {"moves": self.moves, "scoring": self.scoring}

    def render(self) -> str | np.ndarray | None:
        """The text (``"ansi"``, even with ``text=False``) or the drawn board (``"rgb_array"``)."""
        if self.render_mode == "ansi":
            return self._text()
        if self.render_mode == "rgb_array":
            return candy_frame(self._board)
        return None

    # ----------------------------------------------------------------- helpers

    def _load(self, state: Mapping[str, Any]) -> None:
        """Validate and load a scenario state; errors name the offending field."""
        check_fields(state, ("board", "moves_left", "score"))
        accepted = "an 8x8 list of colour indices 0-3"
        board = core.require_grid(
            core.require_field(state, "board", accepted),
            "board",
            (candy.ROWS, candy.COLS),
            allowed=range(candy.N_COLOURS),
            accepted="colour indices 0-3",
        )
        lines = np.argwhere(candy.matched_mask(board))
        if lines.size:
            r, c = (int(v) for v in lines[0])
            raise core.ScenarioError(
                f"field 'board' already contains a line (at row {r}, column {c}); "
                "a scenario board must be stable"
            )
        moves_left = core.require_field(state, "moves_left", "an integer >= 1")
        self._moves_left = scenario_int(moves_left, "moves_left", 1)
        self._score = scenario_int(state.get("score", 0), "score")
        if not candy.has_matching_swap(board):
            board = candy.reshuffle(board, self.np_random)
            self._reshuffles += 1
        self._set_board(board)

    def _set_board(self, board: np.ndarray) -> None:
        self._board = board
        self._counts = candy.swap_clear_counts(board)

    def _observation(self) -> dict[str, Any]:
        return {
            "observation": self._board.astype(np.int8),
            "text": self._text() if self.text else "",
            "action_mask": (self._counts > 0).astype(np.int8),
        }

    def _info(self) -> dict[str, Any]:
        matching = [int(i) for i in np.flatnonzero(self._counts)]
        last = self._last
        waves = list(last.cascade.wave_eliminated) if last else []
        return {
            "valid_actions": [candy.ACTION_NAMES[i] for i in matching],
            "predicates": view.predicates(self._board, self._counts, last, self._moves_left),
            "score": self._score,
            "eliminated": self._eliminated,
            "moves_left": self._moves_left,
            "moves_used": self._moves_used,
            "matching_swaps": len(matching),
            "best_clear": int(self._counts.max()),
            "last_eliminated": sum(waves),
            "last_waves": len(waves),
            "wave_eliminated": waves,
            "last_reward": last.cascade.points if last else 0,
            "reshuffles": self._reshuffles,
        } | ({} if self._illegal_reason is None else {"illegal_reason": self._illegal_reason})

    def _text(self) -> str:
        text = view.render_text(
            self._board, self._counts, self._last, self._score, self._moves_left,
            self._moves_used, self._reshuffles,
        )  # fmt: skip
        return core.printable(text)


def _with_arrays(
    move: candy.Move | None, board: np.ndarray, counts: np.ndarray
) -> candy.Move | None:
    """``move`` holding ``board`` and ``counts`` (the env's), so no two states share arrays."""
    if move is None:
        return None
    return replace(move, cascade=replace(move.cascade, board=board), clear_counts=counts)
