"""Gymnasium adapter for Tetris with macro placements (``cosplay/Tetris-v0``).

The rules are :mod:`cosplay_envs.tetris.rules` (pieces in
:mod:`cosplay_envs.tetris.pieces`); what the player is shown, the numeric observation,
the predicates and the text, is :mod:`cosplay_envs.tetris.text`. This module maps them
onto Gymnasium's API: spaces, reset and scenarios, step and the illegal-action rule,
snapshots, rendering and the env card.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from cosplay_envs import core
from cosplay_envs.illegal import IllegalActionRule
from cosplay_envs.render import check_render_mode
from cosplay_envs.scenario import check_fields, scenario_int, shown
from cosplay_envs.tetris import rules
from cosplay_envs.tetris import text as view
from cosplay_envs.tetris.render import tetris_frame

__all__ = ["TetrisEnv", "TetrisSnapshot"]

SCORINGS = ("lmgame", "nes")
#: The fields ``reset(options={"state": ...})`` reads; any other key is a ScenarioError.
_SCENARIO_FIELDS = ("board", "current", "queue", "lines", "score")


@dataclass(frozen=True, eq=False)
class TetrisSnapshot:
    """A Tetris game in progress, from :meth:`TetrisEnv.snapshot` (``==`` is identity).

    Attributes:
        game: board (read-only), current piece, queue, the rest of the bag and the tallies.
        score: cumulative score under the env's scoring.
        illegal: illegal actions so far.
        lines_cleared: lines the step that led here cleared (0 after ``reset``).
        illegal_reason: that step's ``info["illegal_reason"]``, or ``None``.
        rng: the generator's state (:func:`~cosplay_envs.core.rng_state`): the next bags.
        rng_seed: the env's ``np_random_seed``.
        config: ``(("scoring", s), ("preview", n))`` of the env it came from.
    """

    game: rules.TetrisState
    score: int
    illegal: int
    lines_cleared: int
    illegal_reason: str | None
    rng: dict[str, Any]
    rng_seed: int | None
    config: tuple[tuple[str, Any], ...]


class TetrisEnv(gym.Env[dict[str, Any], np.int64]):
    """Tetris on a 10x20 board, one action per piece placement.

    ## Description
    The seven tetrominoes come from a seeded 7-bag (each consecutive group of 7 pieces is a
    permutation of IOTSZJL), with a preview queue of ``preview`` pieces and no hold. Each step
    places the current piece: the agent names a rotation and a column, the piece drops straight
    down, locks, full rows clear, and the next piece spawns. This is the COS-PLAY / lmgame-bench
    Tetris task with macro actions instead of per-frame controls.

    ## Observation
    ``Dict`` with
    - ``observation``: ``Box(0, 1, (200 + 7 * (1 + preview),), int8)``. Entries 0-199 are the
      board row by row (row 0 at the top, 1 = filled); then 7 entries one-hot encode the
      current piece in the order ``I O T S Z J L``; then 7 entries per preview piece, nearest
      first.
    - ``text``: the prompt an LLM reads (see Text format); empty when ``text=False``.
    - ``action_mask``: ``Box(0, 1, (40,), int8)``, 1 for each legal placement.

    ## Actions
    ``Discrete(40)``: one id per placement of the current piece, a rotation and a column,
    named ``rot{r}_col{c}``; the mask marks the legal ones.
    - What each rotation looks like, which rotations are distinct, how the ids are numbered,
      where the piece comes to rest and when that is legal are stated in the env card
      (``docs/envs/tetris.md``, "Spaces" and "Placements"); in code,
      :data:`cosplay_envs.tetris.pieces.SHAPES` and :func:`cosplay_envs.tetris.pieces.action_id`.
    - A masked (illegal) id is a no-op: the board and piece are unchanged, the step is used,
      the reward is 0 and ``info["illegal_reason"]`` says why. An id outside 0..39 raises
      ``ValueError``. With ``illegal_action="penalty"`` the reward is ``illegal_penalty``
      (default -1.0) instead; ``"terminate"`` also ends the episode
      (:mod:`cosplay_envs.illegal`). Unmasked PPO/DQN need one of the two, or a mask.

    ## Rewards
    ``scoring="lmgame"`` (default, lmgame-bench): +1 per piece placed + 10 per line cleared.
    ``scoring="nes"``: 40 / 100 / 300 / 1200 x (level + 1) for 1 / 2 / 3 / 4 lines at once,
    using the level before the clear; nothing per piece.

    ## Episode end
    Terminated when the next piece cannot spawn (its rotation-0 cells at the top centre,
    columns 3-5, 3-6 for I, 4-5 for O, are taken) or has no legal placement at all.
    ``cosplay/Tetris-v0`` truncates after 200 steps (``max_episode_steps``).

    ## Info
    ``valid_actions`` (names of legal placements), ``action_effects`` (below), ``predicates``,
    ``score`` (cumulative score under the chosen scoring), ``scoring``, ``nes_score``,
    ``lmgame_score`` (both tallies, so results compare with either convention), ``lines``,
    ``level`` (lines // 10), ``pieces``, ``current``, ``queue``, ``stack_height``, ``holes``,
    ``bumpiness``, ``lines_cleared`` (this step), ``illegal_actions`` (count so far) and, on an
    illegal step, ``illegal_reason``.

    ``action_effects`` maps each name in ``valid_actions`` (same order) to what that placement
    would do, computed by the rules (:func:`cosplay_envs.tetris.rules.preview_placements`) and
    printed on its line of the text: ``{"lines": .., "new_holes": .., "height": ..}``, the rows
    it clears, holes after minus holes before (negative when a clear uncovers a hole) and the
    stack height after it and its clears, all ints; ``{}`` once the game is over.

    ## Predicates
    - ``holes`` (int), ``has_holes`` (bool): empty cells with a filled cell above them.
    - ``stack_height`` (int) and ``height_bucket``: ``low`` (0-5), ``medium`` (6-10), ``high``
      (11-15), ``critical`` (16-20).
    - ``surface``: bumpiness ``flat`` (0-5), ``rough`` (6-12), ``jagged`` (13+).
    - ``well_present`` (bool), ``deepest_well`` (int): a well is a column at least 3 rows lower
      than both neighbours (walls count as full height).
    - ``can_clear_line`` (bool), ``best_lines`` (int), ``tetris_ready`` (bool): what the best
      legal placement of the current piece would clear.
    - ``clean_placements`` (int): legal placements that create no new hole.
    - ``current_piece``, ``next_piece`` (letters; ``next_piece`` is ``""`` with no preview),
      ``game_over`` (bool).

    ## Text format
    The board with row and column indices, the current piece with its distinct rotations, the
    queue, the stack statistics and one line per legal placement with the lines it clears, the
    holes it adds and the stack height after it. For the scenario
    ``{"board": <20 empty rows>, "current": "T", "queue": ["I", "O", "S", "Z"]}`` it begins::

        Tetris | score 0 (lmgame) | lines 0 | level 0 | pieces 0
        Board (row 0 at the top; '#' filled, '.' empty):
            0123456789
          0 ..........
          ...
         19 ..........
        Current piece: T   Next: I, O, S, Z
        Rotations of T (leftmost cell = the column you name):
          rot0  rot1  rot2  rot3
          .#.   #.    ###   .#
          ###   ##    .#.   ##
                #.          .#
        Stack height 0 | holes 0 | bumpiness 0
        Legal placements (action: lines cleared, new holes, stack height after):
          rot0_col0: lines 0, new holes 0, height 2
          ...

    See ``docs/envs/tetris.md`` for a full example produced by the env.

    ## Scenario format
    ``reset(options={"state": {...}})`` with ``board`` (20x10 list of 0/1, row 0 at the top, no
    full row), ``current`` (piece letter), ``queue`` (list of exactly ``preview`` letters) and
    optionally ``lines`` (int, sets the level) and ``score`` (int, the starting cumulative score
    under the chosen scoring). Pieces after the queue come from fresh 7-bags. The current piece
    must be able to spawn and have a legal placement. A malformed state, or one with any other
    field, raises ``cosplay_envs.core.ScenarioError`` naming the field.

    ## Arguments
    ``gym.make("cosplay/Tetris-v0", scoring="lmgame", text=True, preview=4, render_mode=None)``
    - ``scoring``: ``"lmgame"`` or ``"nes"``.
    - ``text``: build the text observation (``False`` leaves it empty, for fast training).
    - ``preview``: number of queued pieces shown (0-14).
    - ``render_mode``: ``"ansi"`` makes ``render()`` return the text, ``"rgb_array"`` the
      drawn well (:mod:`cosplay_envs.render`).
    - ``illegal_action`` (``"noop"``, ``"penalty"``, ``"terminate"``) and ``illegal_penalty``
      (-1.0): what a masked placement costs (see Actions).

    ## Snapshots
    ``snapshot()`` returns a frozen :class:`TetrisSnapshot` (the game, the rest of the 7-bag,
    the counters, the generator's state); ``restore(snap)`` puts the env back and returns the
    ``(observation, info)`` it had then, so the same placements bring the same pieces. One
    snapshot restores any number of times. A snapshot of another game, or of an env with
    other ``scoring`` or ``preview``, raises ``ScenarioError``. Through ``gym.make`` use
    ``cosplay_envs.core.snapshot_env`` / ``restore_env`` (they restore the ``TimeLimit`` too).

    ## Version history
    - v0: initial version.
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    def __init__(
        self,
        render_mode: str | None = None,
        scoring: str = "lmgame",
        text: bool = True,
        preview: int = 4,
        illegal_action: str = "noop",
        illegal_penalty: float = -1.0,
    ) -> None:
        if scoring not in SCORINGS:
            raise ValueError(f"scoring must be one of {SCORINGS}, got {scoring!r}")
        if isinstance(preview, bool) or not isinstance(preview, int) or not 0 <= preview <= 14:
            raise ValueError(f"preview must be an int in 0..14, got {preview!r}")
        check_render_mode(render_mode, self.metadata["render_modes"])
        self.render_mode = render_mode
        self.scoring = scoring
        self.text_enabled = bool(text)
        self.preview = preview
        self.illegal_rule = IllegalActionRule(illegal_action, illegal_penalty)
        n_obs = rules.ROWS * rules.COLS + len(rules.PIECES) * (1 + preview)
        numeric = spaces.Box(0, 1, (n_obs,), np.int8)
        self.observation_space = core.discrete_observation_space(numeric, rules.N_ACTIONS)
        self.action_space = spaces.Discrete(rules.N_ACTIONS)
        self._game: rules.TetrisGame | None = None
        self._score = 0
        self._illegal = 0
        #: (lines cleared, illegal reason or None) of the last step: what its info reported.
        self._last: tuple[int, str | None] = (0, None)

    # -- Gymnasium API -------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Start a game from a fresh bag, or from ``options["state"]`` (see Scenario format)."""
        super().reset(seed=seed)
        options = options or {}
        unknown = set(options) - {"state"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; accepted: 'state'")
        self._illegal = 0
        self._last = (0, None)
        if "state" in options:
            self._game, self._score = self._load(options["state"])
        else:
            self._game = rules.TetrisGame(self.np_random, self.preview)
            self._score = 0
        return self._observe()

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        """Place the current piece; a masked id is a no-op (see Actions)."""
        index = core.action_index(action, rules.N_ACTIONS)
        game = self._require_game()
        result = game.place(index)
        if result is None:
            self._illegal += 1
            self._last = (0, rules.illegal_reason(game, index))
            reward = 0
        else:
            reward = result.lmgame_points if self.scoring == "lmgame" else result.nes_points
            self._last = (result.lines, None)
            self._score += reward
        obs, info = self._observe()
        reward, terminated = self.illegal_rule.apply(float(reward), game.over, info)
        return obs, reward, terminated, False, info

    def snapshot(self) -> TetrisSnapshot:
        """Everything that decides the rest of the episode, for :meth:`restore`."""
        game = self._require_game()
        return TetrisSnapshot(
            game.state(),
            self._score,
            self._illegal,
            *self._last,
            core.rng_state(self.np_random),
            self._np_random_seed,
            tuple(self._config().items()),
        )

    def restore(self, snapshot: TetrisSnapshot) -> tuple[dict[str, Any], dict[str, Any]]:
        """Go back to ``snapshot``; returns the ``(observation, info)`` the env had then."""
        core.check_snapshot(snapshot, TetrisSnapshot, self, self._config())
        core.set_np_random(self, snapshot.rng, snapshot.rng_seed)
        self._game = rules.TetrisGame.from_state(snapshot.game, self.np_random)
        self._score, self._illegal = snapshot.score, snapshot.illegal
        self._last = (snapshot.lines_cleared, snapshot.illegal_reason)
        return self._observe()

    def _config(self) -> dict[str, Any]:
        """The constructor arguments a snapshot must share with the env it is restored into."""
        return {"scoring": self.scoring, "preview": self.preview}

    def render(self) -> str | np.ndarray | None:
        """The text (``"ansi"``), the drawn well (``"rgb_array"``), or ``None``."""
        if self.render_mode == "rgb_array":
            return tetris_frame(self._require_game().board)
        if self.render_mode != "ansi":
            return None
        game = self._require_game()
        return self._text(game, rules.preview_placements(game.board, game.heights, game.current))

    # -- internals -----------------------------------------------------------------------

    def _require_game(self) -> rules.TetrisGame:
        if self._game is None:
            raise RuntimeError("call reset() before step(), render() or snapshot()")
        return self._game

    def _load(self, state: Any) -> tuple[rules.TetrisGame, int]:
        check_fields(state, _SCENARIO_FIELDS)
        board = core.require_grid(
            core.require_field(state, "board", "a 20x10 list of 0/1, row 0 at the top"),
            "board",
            (rules.ROWS, rules.COLS),
            allowed=(0, 1),
            accepted="0 (empty) or 1 (filled)",
        )
        full = np.flatnonzero(board.all(axis=1))
        if full.size:
            raise core.ScenarioError(
                f"field 'board' has a full row {int(full[0])}; full rows are cleared at once"
            )
        current = self._letter(core.require_field(state, "current", "a piece letter"), "current")
        queue = core.require_field(state, "queue", f"a list of {self.preview} piece letters")
        if not isinstance(queue, list | tuple) or len(queue) != self.preview:
            raise core.ScenarioError(
                f"field 'queue' must be a list of exactly {self.preview} piece letters, "
                f"got {shown(queue)}"
            )
        pieces = [self._letter(p, "queue") for p in queue]
        lines = self._count(state, "lines")
        score = self._count(state, "score")
        game = rules.TetrisGame(self.np_random, self.preview, board, current, pieces, lines)
        if game.over:
            raise core.ScenarioError(
                f"field 'board' leaves no room for the current piece {rules.PIECES[current]!r}"
                " (it cannot spawn or has no legal placement)"
            )
        return game, score

    @staticmethod
    def _letter(value: Any, field: str) -> int:
        try:
            return rules.piece_index(value)
        except ValueError as exc:
            raise core.ScenarioError(f"field {field!r}: {exc}") from None

    @staticmethod
    def _count(state: Mapping[str, Any], field: str) -> int:
        return scenario_int(state.get(field, 0), field)

    def _observe(self) -> tuple[dict[str, Any], dict[str, Any]]:
        game = self._require_game()
        previews = rules.preview_placements(game.board, game.heights, game.current)
        if game.over:
            previews.mask[:] = 0
        obs = {
            "observation": view.encode(game, self.observation_space["observation"].shape[0]),
            "text": self._text(game, previews) if self.text_enabled else "",
            "action_mask": previews.mask.copy(),
        }
        info = self._info(game, previews, self._last[0])
        if self._last[1] is not None:
            info["illegal_reason"] = self._last[1]
        return obs, info

    def _info(
        self, game: rules.TetrisGame, previews: rules.Previews, lines_cleared: int
    ) -> dict[str, Any]:
        legal = np.flatnonzero(previews.mask)
        predicates = view.predicates(game, previews)
        return {
            "valid_actions": [rules.ACTION_NAMES[a] for a in legal],
            "action_effects": view.action_effects(previews),
            "predicates": predicates,
            "score": self._score,
            "scoring": self.scoring,
            "nes_score": game.nes_score,
            "lmgame_score": game.lmgame_score,
            "lines": game.lines,
            "level": game.level,
            "pieces": game.pieces,
            "current": rules.PIECES[game.current],
            "queue": [rules.PIECES[p] for p in game.queue],
            "stack_height": predicates["stack_height"],
            "holes": predicates["holes"],
            "bumpiness": rules.bumpiness(game.heights),
            "lines_cleared": lines_cleared,
            "illegal_actions": self._illegal,
        }

    def _text(self, game: rules.TetrisGame, previews: rules.Previews) -> str:
        return core.printable(view.render_text(game, previews, self._score, self.scoring))
