"""Gymnasium adapter for 2048; the rules live in :mod:`cosplay_envs.twenty48.rules`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from cosplay_envs.core import (
    action_index,
    check_snapshot,
    discrete_observation_space,
    require_field,
    require_grid,
    rng_state,
    set_np_random,
)
from cosplay_envs.illegal import IllegalActionRule
from cosplay_envs.render import check_render_mode
from cosplay_envs.scenario import check_fields, scenario_int
from cosplay_envs.twenty48 import rules
from cosplay_envs.twenty48.render import twenty48_frame

__all__ = ["EFFECT_KEYS", "TwentyFortyEightEnv", "TwentyFortyEightSnapshot"]

_TILE_VALUES = [0] + [1 << e for e in range(1, rules.MAX_EXPONENT + 1)]
#: Board cells as fixed-width text, indexed by exponent (width 7 fits 131072).
_CELL_TEXT = ["      ."] + [f"{1 << e:>7}" for e in range(1, rules.MAX_EXPONENT + 1)]

# Everything that depends only on which moves are legal, indexed by the 4-bit legal index
# (bit 3 = up, bit 2 = right, bit 1 = down, bit 0 = left), so a step builds none of it.
_LEGAL_BITS = [tuple(bool(i >> (3 - d) & 1) for d in range(4)) for i in range(16)]
_MASKS = [np.array(bits, dtype=np.int8) for bits in _LEGAL_BITS]
_VALID = [
    tuple(n for n, ok in zip(rules.DIRECTIONS, bits, strict=True) if ok) for bits in _LEGAL_BITS
]
#: (direction id, name) of each legal move, in action-id order: the keys of action_effects.
_LEGAL_IDS = [
    tuple((d, n) for d, (n, ok) in enumerate(zip(rules.DIRECTIONS, bits, strict=True)) if ok)
    for bits in _LEGAL_BITS
]
_N_LEGAL = [len(v) for v in _VALID]
_LEGAL_TEXT = [", ".join(v) if v else "none (game over)" for v in _VALID]

#: The keys of each ``info["action_effects"]`` entry, in :data:`rules.Effect` order.
EFFECT_KEYS = ("merges", "score", "empty", "corner", "ordered", "pairs")
_MOVES_HEADER = "Moves (what each slide does and leaves, before the new tile):"
#: One legal move's line of the text, %-formatted with its rules.Effect.
_EFFECT_TEXT = "merges %d, +%d points, %d empty, corner %d, %d ordered, %d pairs"
_ILLEGAL_TEXT = [f"  {name}: illegal (the board would not change)" for name in rules.DIRECTIONS]
_ILLEGAL_REASON = [f"moving {name} would not change the board" for name in rules.DIRECTIONS]


def _empty_bucket(n: int) -> str:
    """Coarse empty-cell count, the granularity a skill precondition needs."""
    if n == 0:
        return "none"
    if n <= 3:
        return "low"
    if n <= 7:
        return "medium"
    return "high"


_EMPTY_BUCKET = [_empty_bucket(n) for n in range(17)]


@dataclass(frozen=True)
class TwentyFortyEightSnapshot:
    """A 2048 game in progress, from :meth:`TwentyFortyEightEnv.snapshot`.

    Attributes:
        board: the 16 cells as log2 exponents, row-major (a tuple: nothing to alias).
        score: cumulative merge score.
        moves: board-changing moves so far.
        illegal_moves: no-op moves so far.
        last_reward: the reward of the step that led here (0 after ``reset``), for its info.
        last_illegal: the direction id of the illegal move that led here, or ``None``.
        rng: the generator's state (:func:`~cosplay_envs.core.rng_state`): the tile spawns.
        rng_seed: the env's ``np_random_seed``.
        config: constructor arguments that change the game; 2048 has none.
    """

    board: tuple[int, ...]
    score: int
    moves: int
    illegal_moves: int
    last_reward: int
    last_illegal: int | None
    rng: dict[str, Any]
    rng_seed: int | None
    config: tuple[tuple[str, Any], ...] = ()


class TwentyFortyEightEnv(gym.Env):
    """2048 on a 4x4 board, with a text view for LLM agents.

    ## Description
    Tiles slide as far as they can in the chosen direction; two equal tiles that meet merge
    into one of twice the value, and a tile formed by a merge does not merge again in the same
    move. After every move that changes the board a new tile appears on a uniformly chosen
    empty cell: a 2 with probability 0.9, otherwise a 4. A fresh game starts with two such
    tiles. Tiles stop at 131072 (2**17, the largest a 4x4 board can build): two of them
    do not merge.

    ## Observation
    ``Dict`` with
    - ``observation``: ``Box(0, 17, (4, 4), uint8)``, the board as log2 exponents
      (0 = empty, ``k`` = tile ``2**k``), row 0 at the top;
    - ``text``: the text view below (empty when ``text=False``);
    - ``action_mask``: ``Box(0, 1, (4,), int8)``, 1 where the move would change the board.

    ## Actions
    ``Discrete(4)``: 0 ``up``, 1 ``right``, 2 ``down``, 3 ``left``.

    ## Rewards
    The sum of the values of the tiles formed by merges in the move (``[2, 2, 2, 2]`` left
    gives ``[4, 4, 0, 0]`` and 8), the native 2048 score and lmgame-bench's.

    ## Episode end
    Terminated when no move changes the board. Truncation is the ``TimeLimit`` of the
    registration: 200 steps, the COS-PLAY protocol.

    An illegal move (masked: it would not change the board) is a no-op that uses a step:
    reward 0, no tile spawns, ``info["illegal_moves"]`` goes up by one and
    ``info["illegal_reason"]`` says why. An id outside ``0..3`` raises ``ValueError``.
    With ``illegal_action="penalty"`` the reward is ``illegal_penalty`` (default -1.0) instead;
    ``"terminate"`` also ends the episode (:mod:`cosplay_envs.illegal`). Unmasked PPO/DQN
    need one of the two, or an action mask: the silent no-op gives them no signal.

    ## Info
    - ``valid_actions``: names of the legal moves, in action-id order;
    - ``action_effects``: for each name in ``valid_actions`` (same order), what that slide
      would do before the new tile spawns, computed by the rules
      (:func:`cosplay_envs.twenty48.rules.slide_effects`, the same result as
      :func:`~cosplay_envs.twenty48.rules.move` and
      :func:`~cosplay_envs.twenty48.rules.board_shape`) and printed on its line of the text:
      ``{"merges": .., "score": .., "empty": .., "corner": .., "ordered": .., "pairs": ..}``,
      the merges it makes (each turns two tiles into one), the points they earn (the step's
      reward), the empty cells right after the slide, and how that board is arranged for the
      moves after it: ``corner`` 1 when a largest tile sits in a corner, ``ordered`` the rows
      and columns (of 8) whose tiles never fall, or never rise, along the line (an empty cell
      counts as the smallest), ``pairs`` the equal neighbours along rows and columns with
      empty cells skipped (the merges a next slide could make). The last three are what the
      usual 2048 heuristics reward beyond empty cells (the scripted expectimax's among them),
      so a reader of the text can weigh a slide as they do. All ints, ``{}`` when the game is
      over;
    - ``predicates``: see below;
    - ``score``: cumulative merge score; ``step_score``: this step's reward;
    - ``max_tile``, ``empty_cells``: tile value and count of empty cells now;
    - ``moves``: board-changing moves so far; ``illegal_moves``: no-op moves so far;
    - ``illegal_reason``: present only after an illegal move.

    ## Predicates
    - ``max_tile`` (int) and ``max_tile_in_corner`` (bool): the largest tile and whether one
      copy of it sits in a corner;
    - ``empty_cells`` (int) and ``empty_bucket`` (str): ``none`` (0), ``low`` (1-3),
      ``medium`` (4-7) or ``high`` (8+);
    - ``merges_available`` (bool): some legal move merges tiles;
    - ``legal_moves`` (int) and ``can_up``, ``can_right``, ``can_down``, ``can_left`` (bool);
    - ``game_over`` (bool): no move changes the board.

    ## Text format
    The board (tile values, ``.`` for empty), score, max tile, empty cells, and for each
    direction either that it is illegal or its ``action_effects`` (before the new tile
    spawns). For the scenario
    ``{"board": [[2, 4, 8, 16], [0, 2, 8, 16], [0, 0, 2, 4], [0, 0, 0, 2]], "score": 60}``::

        2048 board (tile values, . = empty):
              2      4      8     16
              .      2      8     16
              .      .      2      4
              .      .      .      2
        Score: 60
        Max tile: 16
        Empty cells: 6
        Moves (what each slide does and leaves, before the new tile):
          up: merges 2, +48 points, 8 empty, corner 1, 8 ordered, 1 pairs
          right: illegal (the board would not change)
          down: merges 2, +48 points, 8 empty, corner 0, 4 ordered, 3 pairs
          left: merges 0, +0 points, 6 empty, corner 1, 4 ordered, 3 pairs
        Legal moves: up, down, left

    ## Scenario format
    ``reset(options={"state": {"board": [[...] * 4] * 4, "score": 0}})``: ``board`` is a 4x4
    list of tile values (0 or powers of two from 2 to 131072), loaded as-is with no spawn;
    ``score`` (optional, default 0) is a non-negative integer starting score. A malformed
    state, or one with any other field (a misspelt ``score`` is not silently dropped), raises
    :class:`~cosplay_envs.core.ScenarioError` naming the field.

    ## Arguments
    ``gym.make("cosplay/2048-v0", text=True, render_mode=None)``; ``text=False`` leaves the
    text field empty (faster, for numeric-only learners); ``max_episode_steps`` overrides the
    step cap; ``illegal_action="noop"|"penalty"|"terminate"`` and ``illegal_penalty=-1.0``
    (above).

    ## Snapshots
    ``snapshot()`` returns a frozen :class:`TwentyFortyEightSnapshot` (board, score, counters,
    the last step's reward and illegal move, the generator's state); ``restore(snap)`` puts the
    env back and returns the ``(observation, info)`` it had then, so the same actions spawn
    the same tiles. One snapshot restores any number of times; a snapshot of another game
    raises ``ScenarioError``. Through ``gym.make`` use ``cosplay_envs.core.snapshot_env`` /
    ``restore_env``, which also restore the ``TimeLimit`` step count.

    ## Version history
    - v0: initial release.
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    def __init__(
        self,
        render_mode: str | None = None,
        text: bool = True,
        illegal_action: str = "noop",
        illegal_penalty: float = -1.0,
    ) -> None:
        check_render_mode(render_mode, self.metadata["render_modes"])
        self.render_mode = render_mode
        self.text = bool(text)
        self.illegal_rule = IllegalActionRule(illegal_action, illegal_penalty)
        numeric = spaces.Box(0, rules.MAX_EXPONENT, (rules.SIZE, rules.SIZE), np.uint8)
        self.observation_space = discrete_observation_space(numeric, 4)
        self.action_space = spaces.Discrete(4)
        self._score = 0
        self._moves = 0
        self._illegal = 0
        #: (reward, illegal direction or None) of the last step: what its info reported.
        self._last: tuple[int, int | None] = (0, None)
        self._started = False
        self._set_board((0,) * 16)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Start a game: two random tiles, or the scenario in ``options["state"]``."""
        super().reset(seed=seed)
        state = (options or {}).get("state")
        if state is None:
            board = rules.new_game(self.np_random)
            self._score = 0
        else:
            board, self._score = _load_scenario(state)
        self._moves = 0
        self._illegal = 0
        self._last = (0, None)
        self._started = True
        self._set_board(board)
        return self._observation(), self._info(0)

    def step(self, action: Any) -> tuple[dict[str, Any], int, bool, bool, dict[str, Any]]:
        """Slide, score the merges and spawn a tile; an illegal move is a counted no-op."""
        # Plain ints skip the general validation: they are the common case and the check
        # costs as much as a tenth of a step. Anything else goes through action_index.
        direction = action if type(action) is int and 0 <= action < 4 else action_index(action, 4)
        changed, reward, _, lines = self._outcomes[direction]
        if changed:
            board, _, _ = rules.spawn(rules.result_board(direction, lines), self.np_random)
            self._score += reward
            self._moves += 1
            self._set_board(board)
            self._last = (reward, None)
            info = self._info(reward)
        else:
            self._illegal += 1
            self._last = (0, direction)
            info = self._info(0)
            info["illegal_reason"] = _ILLEGAL_REASON[direction]
        reward, terminated = self.illegal_rule.apply(reward, self._legal == 0, info)
        return self._observation(), reward, terminated, False, info

    def snapshot(self) -> TwentyFortyEightSnapshot:
        """Everything that decides the rest of the episode, for :meth:`restore`."""
        if not self._started:
            raise RuntimeError("call reset() before snapshot(): there is no game to capture")
        return TwentyFortyEightSnapshot(
            self._board,
            self._score,
            self._moves,
            self._illegal,
            *self._last,
            rng_state(self.np_random),
            self._np_random_seed,
        )

    def restore(self, snapshot: TwentyFortyEightSnapshot) -> tuple[dict[str, Any], dict[str, Any]]:
        """Go back to ``snapshot``; returns the ``(observation, info)`` the env had then."""
        check_snapshot(snapshot, TwentyFortyEightSnapshot, self, {})
        set_np_random(self, snapshot.rng, snapshot.rng_seed)
        self._score = snapshot.score
        self._moves = snapshot.moves
        self._illegal = snapshot.illegal_moves
        self._last = (snapshot.last_reward, snapshot.last_illegal)
        self._started = True
        self._set_board(snapshot.board)
        info = self._info(snapshot.last_reward)
        if snapshot.last_illegal is not None:
            info["illegal_reason"] = _ILLEGAL_REASON[snapshot.last_illegal]
        return self._observation(), info

    def render(self) -> str | np.ndarray | None:
        """The text view (``"ansi"``), the drawn board (``"rgb_array"``), or ``None``."""
        if self.render_mode == "ansi":
            return self._render_text()
        if self.render_mode == "rgb_array":
            return twenty48_frame(np.frombuffer(bytes(self._board), np.uint8).reshape(4, 4))
        return None

    def _set_board(self, board: rules.Board) -> None:
        """Install a new board and derive, once, what obs, text and info all read from it."""
        self._board = board
        top = self._top = max(board)
        o = self._outcomes = rules.outcomes_small(board) if top < 16 else rules.outcomes(board)
        #: Legal moves as a 4-bit index (bit 3 = up ... bit 0 = left) into the caches below.
        self._legal = (o[0][0] << 3) | (o[1][0] << 2) | (o[2][0] << 1) | o[3][0]
        self._empty = board.count(0)
        #: Each move's rules.Effect or None: info's action_effects, the text.
        self._effects = rules.slide_effects(board, o)
        self._text_cache: str | None = None

    def _observation(self) -> dict[str, Any]:
        return {
            # bytearray, not bytes: the array must be writable like any numpy observation.
            "observation": np.ndarray((4, 4), np.uint8, bytearray(self._board)),
            "text": self._render_text() if self.text else "",
            "action_mask": _MASKS[self._legal].copy(),
        }

    def _render_text(self) -> str:
        # Illegal moves leave board and score alone, so their text is the cached one. The
        # text is built only from ASCII letters, digits and punctuation and so always lies in
        # the Text space; core.printable's per-character scan would cost more than the whole
        # rest of a step (the tests check membership instead).
        if self._text_cache is not None:
            return self._text_cache
        b = self._board
        cell = _CELL_TEXT
        e0, e1, e2, e3 = self._effects
        illegal = _ILLEGAL_TEXT
        # One f-string (a single BUILD_STRING) is about a third cheaper than %-formatting the
        # same text from a template, and this is most of a text-on step.
        text = (
            "2048 board (tile values, . = empty):\n"
            f"{cell[b[0]]}{cell[b[1]]}{cell[b[2]]}{cell[b[3]]}\n"
            f"{cell[b[4]]}{cell[b[5]]}{cell[b[6]]}{cell[b[7]]}\n"
            f"{cell[b[8]]}{cell[b[9]]}{cell[b[10]]}{cell[b[11]]}\n"
            f"{cell[b[12]]}{cell[b[13]]}{cell[b[14]]}{cell[b[15]]}\n"
            f"Score: {self._score}\nMax tile: {_TILE_VALUES[self._top]}\n"
            f"Empty cells: {self._empty}\n"
            f"{_MOVES_HEADER}\n"
            f"{f'  up: {_EFFECT_TEXT % e0}' if e0 else illegal[0]}\n"
            f"{f'  right: {_EFFECT_TEXT % e1}' if e1 else illegal[1]}\n"
            f"{f'  down: {_EFFECT_TEXT % e2}' if e2 else illegal[2]}\n"
            f"{f'  left: {_EFFECT_TEXT % e3}' if e3 else illegal[3]}\n"
            f"Legal moves: {_LEGAL_TEXT[self._legal]}"
        )
        self._text_cache = text
        return text

    def _info(self, step_score: int) -> dict[str, Any]:
        b = self._board
        o = self._outcomes
        top = self._top
        legal = self._legal
        can_up, can_right, can_down, can_left = _LEGAL_BITS[legal]
        max_tile = _TILE_VALUES[top]
        effects = self._effects
        return {
            "valid_actions": list(_VALID[legal]),
            "action_effects": {  # EFFECT_KEYS, written out: a dict literal beats a zip here
                name: {
                    "merges": effects[d][0],
                    "score": effects[d][1],
                    "empty": effects[d][2],
                    "corner": effects[d][3],
                    "ordered": effects[d][4],
                    "pairs": effects[d][5],
                }
                for d, name in _LEGAL_IDS[legal]
            },
            "predicates": {
                "max_tile": max_tile,
                "max_tile_in_corner": top > 0
                and (b[0] == top or b[3] == top or b[12] == top or b[15] == top),
                "empty_cells": self._empty,
                "empty_bucket": _EMPTY_BUCKET[self._empty],
                "merges_available": o[0][1] > 0 or o[1][1] > 0 or o[2][1] > 0 or o[3][1] > 0,
                "legal_moves": _N_LEGAL[legal],
                "can_up": can_up,
                "can_right": can_right,
                "can_down": can_down,
                "can_left": can_left,
                "game_over": legal == 0,
            },
            "score": self._score,
            "step_score": step_score,
            "max_tile": max_tile,
            "empty_cells": self._empty,
            "moves": self._moves,
            "illegal_moves": self._illegal,
        }


def _load_scenario(state: Any) -> tuple[rules.Board, int]:
    """Validate a scenario dict and return (board of exponents, starting score)."""
    check_fields(state, ("board", "score"))
    grid = require_field(state, "board", "a 4x4 list of tile values, 0 = empty")
    values = require_grid(
        grid,
        "board",
        (rules.SIZE, rules.SIZE),
        allowed=_TILE_VALUES,
        accepted=f"0 or a power of two from 2 to {_TILE_VALUES[-1]}",
    )
    score = scenario_int(state.get("score", 0), "score")
    return rules.from_values(values.tolist()), score
