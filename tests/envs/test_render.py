"""``rgb_array`` rendering: exact pixels for known boards, frames that follow the game.

The frames are numpy drawings (each game's ``render`` module) for 2048, Candy and Tetris, and the
NES screen for Mario; ``gymnasium.utils.play`` and ``RecordVideo`` on them are tested in
``test_play_video.py``.
"""

from __future__ import annotations

import os

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import cosplay_envs
from cosplay_envs.candy.render import candy_frame
from cosplay_envs.render import CELL, GAP, cell_origin
from cosplay_envs.tetris.render import tetris_frame

BOARD_2048 = {"board": [[2, 0, 0, 0], [0, 2048, 0, 0], [0, 0, 0, 0], [0, 0, 0, 4]]}


def _centre_of(frame: np.ndarray, r: int, c: int) -> tuple[int, ...]:
    """The pixel at the top-left inner corner of cell (r, c): away from any digit."""
    y, x = cell_origin(r, c)
    return tuple(int(v) for v in frame[y + 1, x + 1])


@pytest.mark.parametrize("env_id", cosplay_envs.SINGLE_PLAYER_IDS)
def test_rgb_array_shape_dtype_and_declared(env_id: str) -> None:
    """Every single-player game declares ``rgb_array`` and renders ``(H, W, 3)`` ``uint8``."""
    if "SuperMario" in env_id:
        pytest.importorskip("nes_py")
    env = gym.make(env_id, render_mode="rgb_array")
    assert env.metadata["render_modes"] == ["ansi", "rgb_array"]
    env.reset(seed=0)
    frame = env.render()
    expected = {
        "cosplay/2048-v0": (138, 138, 3),
        "cosplay/Candy-v0": (274, 274, 3),
        "cosplay/Tetris-v0": (682, 342, 3),
        "cosplay/SuperMario-v0": (240, 256, 3),
    }[env_id]
    assert frame.shape == expected and frame.dtype == np.uint8
    frame[:] = 0  # a copy: scribbling on it leaves the next frame alone
    assert env.render().any()
    env.close()


def test_twenty48_exact_pixels() -> None:
    """Known board: tile colours by exponent, gap lines in the board colour, digits drawn."""
    env = gym.make("cosplay/2048-v0", render_mode="rgb_array")
    env.reset(seed=0, options={"state": BOARD_2048})
    frame = env.render()
    assert frame.shape == (GAP + 4 * (CELL + GAP),) * 2 + (3,)
    assert _centre_of(frame, 0, 0) == (238, 228, 218)  # a 2
    assert _centre_of(frame, 1, 1) == (237, 194, 46)  # 2048
    assert _centre_of(frame, 3, 3) == (237, 224, 200)  # a 4
    assert _centre_of(frame, 2, 2) == (205, 193, 180)  # empty
    assert tuple(frame[0, 0]) == (187, 173, 160)  # the frame line
    # The "2" in cell (0, 0) is centred at scale 2: its top bar is dark digit colour.
    y, x = cell_origin(0, 0)
    top = frame[y + (CELL - 10) // 2, x + (CELL - 6) // 2 : x + (CELL - 6) // 2 + 6]
    assert (top == (119, 110, 101)).all()
    # 2048 gets four light digits: the cell holds both the tile colour and the digit colour.
    y, x = cell_origin(1, 1)
    colours = {tuple(p) for p in frame[y : y + CELL, x : x + CELL].reshape(-1, 3)}
    assert colours == {(237, 194, 46), (249, 246, 242)}


def test_twenty48_frame_follows_the_board() -> None:
    """A move changes the frame exactly where tiles moved; an illegal one changes nothing."""
    env = gym.make("cosplay/2048-v0", render_mode="rgb_array")
    env.reset(seed=0, options={"state": BOARD_2048})
    before = env.render()
    env.step(3)  # left: the 2048 moves to column 0 (a tile spawns somewhere)
    after = env.render()
    gold = (237, 194, 46)
    assert _centre_of(after, 1, 0) == gold and _centre_of(before, 1, 0) != gold
    corner = {"board": [[2, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]]}
    env.reset(seed=0, options={"state": corner})
    frozen = env.render()
    env.step(3)  # left changes nothing: a masked no-op, and the frame stays as it was
    assert np.array_equal(env.render(), frozen)


def test_candy_and_tetris_exact_pixels() -> None:
    """Candy cells take R G B Y; Tetris filled cells are grey, empty ones near-black."""
    board = np.zeros((8, 8), dtype=np.int64)
    board[0, 1], board[7, 7], board[3, 4] = 1, 2, 3
    frame = candy_frame(board)
    assert _centre_of(frame, 0, 0) == (220, 50, 47)
    assert _centre_of(frame, 0, 1) == (60, 180, 75)
    assert _centre_of(frame, 7, 7) == (38, 110, 220)
    assert _centre_of(frame, 3, 4) == (240, 200, 30)
    well = np.zeros((20, 10), dtype=np.uint8)
    well[19, :4] = 1
    frame = tetris_frame(well)
    assert frame.shape == (682, 342, 3)
    assert _centre_of(frame, 19, 3) == (200, 200, 210) and _centre_of(frame, 19, 4) == (16, 16, 24)
    assert tuple(frame[GAP + CELL, GAP]) == (60, 60, 72)  # a line between rows


def test_tetris_frame_changes_after_a_placement() -> None:
    """A placement fills cells: the frame after it differs from the empty well's."""
    env = gym.make("cosplay/Tetris-v0", render_mode="rgb_array")
    env.reset(seed=0)
    before = env.render()
    env.step(int(np.flatnonzero(env.unwrapped._observe()[0]["action_mask"])[0]))
    assert not np.array_equal(before, env.render())


def test_bad_render_mode_names_the_accepted_ones() -> None:
    """An unknown mode fails at construction, listing every mode the env has."""
    from cosplay_envs.candy.env import CandyCrushEnv  # noqa: PLC0415  (the raw class)

    with pytest.raises(ValueError, match="render_mode must be None or 'ansi' or 'rgb_array'"):
        CandyCrushEnv(render_mode="video")


def test_human_mode_is_gymnasiums_window_over_our_frames() -> None:
    """``gym.make(..., render_mode="human")`` wraps ``rgb_array`` in ``HumanRendering``."""
    pytest.importorskip("pygame")
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    with pytest.warns(UserWarning, match="HumanRendering wrapper is being applied"):
        env = gym.make("cosplay/Tetris-v0", render_mode="human")
    assert isinstance(env, gym.wrappers.HumanRendering) and env.render_mode == "human"
    env.reset(seed=0)
    env.step(3)
    env.close()


@pytest.mark.parametrize("env_id", ["cosplay/2048-v0", "cosplay/Tetris-v0"])
def test_check_env_renders_every_mode(env_id: str) -> None:
    """Gymnasium's checker remakes the env per declared mode and renders it."""
    check_env(gym.make(env_id, render_mode="rgb_array").unwrapped, skip_render_check=False)
