"""Play the single-player games by keyboard with ``gymnasium.utils.play`` (the ``video`` extra).

``python -m cosplay_envs.play cosplay/Tetris-v0`` opens a pygame window over the env's
``rgb_array`` frames; :data:`KEYS_TO_ACTION` is each game's keyboard layout and
:func:`play` calls Gymnasium's ``play`` with it. Gymnasium's loop steps the env once per
frame, with ``noop`` when no key is down, which suits Mario (real time, action 0 is
``noop``) but not the turn-based games, where every action is a move and a key held for a
few frames would be several moves. For those, :class:`OneMovePerKeyPress` turns the frame
loop into one move per key press: only a change to a new key combination steps the env;
frames with no key (``noop=None``) or the same keys still held step nothing.

Layouts (``help`` of the CLI prints them):

* 2048: ``w a s d`` or the arrow keys;
* Candy: a digit (the row, ``1`` = top) and a letter (the column) pressed together: a letter
  of ``q w e r t y u`` swaps that candy with its right neighbour, one of
  ``a s d f g h j k`` with the candy below it (``1`` + ``q`` is action 56, ``(0,0)`` with
  ``(0,1)``; ``1`` + ``a`` is action 0, ``(0,0)`` with ``(1,0)``);
* Tetris: the keyboard's four rows are the four rotations and its ten columns the ten
  columns of the well: ``1 2 ... 0`` rotation 0, ``q w ... p`` rotation 1, ``a s ... ;``
  rotation 2, ``z x ... /`` rotation 3 (``e`` is ``rot1_col2``, action 12);
* Super Mario Bros: ``a``/``d`` or left/right to walk, space to jump (A), ``s`` or down to
  duck; a direction with space is a running jump.

``Esc`` or closing the window ends the session.
"""

from __future__ import annotations

import sys
import warnings
from collections.abc import Callable, Sequence
from typing import Any, SupportsFloat

import gymnasium as gym

from cosplay_envs.candy.actions import action_id as candy_action_id
from cosplay_envs.tetris.pieces import action_id as tetris_action_id

__all__ = ["KEYS_TO_ACTION", "TURN_BASED", "OneMovePerKeyPress", "keys_to_action", "main", "play"]

Keys = tuple[str | int, ...]

# SDL2 key codes of the arrow keys (pygame.K_UP ...), so the layouts need no pygame import.
K_RIGHT, K_LEFT, K_DOWN, K_UP = 1073741903, 1073741904, 1073741905, 1073741906

_TETRIS_ROWS = ("1234567890", "qwertyuiop", "asdfghjkl;", "zxcvbnm,./")

#: Env id -> keys pressed together -> action id.
KEYS_TO_ACTION: dict[str, dict[Keys, int]] = {
    "cosplay/2048-v0": {
        **{(k,): a for a, k in enumerate("wdsa")},
        **{(k,): a for a, k in enumerate((K_UP, K_RIGHT, K_DOWN, K_LEFT))},
    },
    "cosplay/Candy-v0": {
        **{
            (str(r + 1), "qwertyu"[c]): candy_action_id((r, c), (r, c + 1))
            for r in range(8)
            for c in range(7)
        },
        **{
            (str(r + 1), "asdfghjk"[c]): candy_action_id((r, c), (r + 1, c))
            for r in range(7)
            for c in range(8)
        },
    },
    "cosplay/Tetris-v0": {
        (key,): tetris_action_id(rotation, column)
        for rotation, row in enumerate(_TETRIS_ROWS)
        for column, key in enumerate(row)
    },
    "cosplay/SuperMario-v0": {
        **{(k,): 1 for k in ("d", K_RIGHT)},
        **{(k, " "): 2 for k in ("d", K_RIGHT)},
        (" ",): 3,
        **{(k,): 4 for k in ("a", K_LEFT)},
        **{(k, " "): 5 for k in ("a", K_LEFT)},
        **{(k,): 6 for k in ("s", K_DOWN)},
    },
}

#: The games where each key press is one move (played through :class:`OneMovePerKeyPress`).
TURN_BASED = frozenset({"cosplay/2048-v0", "cosplay/Candy-v0", "cosplay/Tetris-v0"})


def keys_to_action(env_id: str) -> dict[Keys, int]:
    """A copy of ``env_id``'s layout, for ``gymnasium.utils.play.play(keys_to_action=...)``."""
    if env_id not in KEYS_TO_ACTION:
        raise ValueError(f"no keyboard layout for {env_id!r}; layouts: {', '.join(KEYS_TO_ACTION)}")
    return dict(KEYS_TO_ACTION[env_id])


class OneMovePerKeyPress(gym.Wrapper):
    """Step the env only when the action changes to a new one; ``None`` is "no key".

    ``gymnasium.utils.play`` calls ``step`` every frame: with the keys held (the same
    action again) or none (``noop``, here ``None``). Only the first frame of a new key
    combination reaches the env; the others return the last observation and info with
    reward 0, not done. :attr:`moves` counts the steps that reached the env.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self._held: Any = None
        self._last: tuple[Any, dict[str, Any]] | None = None
        self.moves = 0

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """Reset the env and forget the held keys."""
        obs, info = self.env.reset(**kwargs)
        self._held, self._last, self.moves = None, (obs, info), 0
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """One move if ``action`` is new and not ``None``; else nothing happens."""
        if self._last is None:
            raise RuntimeError("call reset() before step()")
        repeat = action is None or action == self._held
        self._held = action
        if repeat:
            obs, info = self._last
            return obs, 0.0, False, False, info
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._last, self.moves = (obs, info), self.moves + 1
        return obs, reward, terminated, truncated, info


def play(
    env_id: str,
    *,
    seed: int | None = None,
    zoom: float | None = None,
    fps: int | None = None,
    callback: Callable[..., Any] | None = None,
    **make_kwargs: Any,
) -> None:
    """Open a window and play ``env_id`` with its :data:`KEYS_TO_ACTION` layout.

    ``zoom`` defaults to a window about 600 pixels tall; ``fps`` to 30 for the turn-based
    games (frames are redrawn, moves wait for keys) and the env's ``render_fps`` for Mario;
    ``make_kwargs`` go to ``gym.make`` (``illegal_action=...``, ``world=...``). ``callback``
    is Gymnasium's (called every frame, with ``None`` as the action when no key is down).
    """
    play_loop = _load_play()
    layout = keys_to_action(env_id)
    env = gym.make(env_id, render_mode="rgb_array", **make_kwargs)
    turn_based = env_id in TURN_BASED
    if turn_based:
        env = OneMovePerKeyPress(env)
    if zoom is None:
        env.reset(seed=seed)
        zoom = max(1.0, 600 / env.render().shape[0])
    if fps is None:
        fps = 30 if turn_based else env.metadata.get("render_fps", 30)
    try:
        play_loop(
            env,
            fps=fps,
            zoom=zoom,
            callback=callback,
            keys_to_action=layout,
            seed=seed,
            noop=None if turn_based else 0,
        )
    finally:
        env.close()


def _load_play() -> Callable[..., Any]:
    """``gymnasium.utils.play.play``, imported without changing matplotlib's backend.

    Importing that module calls ``matplotlib.use("TkAgg")`` (for its live plots), which
    leaves a headless process unable to import pyplot later. Importing pyplot first keeps
    the backend the process already has (Gymnasium's switch then fails and is ignored, with
    a misleading "matplotlib is not installed" warning, silenced here).
    """
    import matplotlib.pyplot  # noqa: F401  (see the docstring)

    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*matplotlib is not installed")
            from gymnasium.utils import play as gym_play  # needs pygame (the video extra)
    except gym.error.DependencyNotInstalled as exc:
        raise gym.error.DependencyNotInstalled(
            "playing by keyboard needs pygame: pip install 'cosplay[video]'"
        ) from exc
    return gym_play.play


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m cosplay_envs.play ENV_ID [SEED]``; ``help`` prints the layouts."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args and args[0] in ("help", "-h", "--help"):
        print(__doc__)
        return 0
    if not args or args[0] not in KEYS_TO_ACTION or len(args) > 2:
        ids = ", ".join(KEYS_TO_ACTION)
        print(f"usage: python -m cosplay_envs.play ENV_ID [SEED]; ENV_ID is one of {ids}")
        return 2
    if len(args) > 1 and not args[1].isdigit():
        print(f"SEED must be a non-negative integer, got {args[1]!r}")
        return 2
    play(args[0], seed=int(args[1]) if len(args) > 1 else None)
    return 0


if __name__ == "__main__":
    sys.exit(main())
