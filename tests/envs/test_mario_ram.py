"""Unit tests of the pure Super Mario Bros RAM decoding on crafted RAM (no emulator needed)."""

from __future__ import annotations

import sys
import types

import numpy as np
import pytest
from gymnasium.error import DependencyNotInstalled

from cosplay_envs.mario import features as mf
from cosplay_envs.mario import ram as mr


def level_ram(mario_x: int = 160, mario_y: int = 176) -> np.ndarray:
    """RAM of a level with ground on rows 11-12 of every loaded column (0..31)."""
    ram = np.zeros(2048, dtype=np.uint8)
    ram[0x6D], ram[0x86] = divmod(mario_x, 256)
    ram[0xCE] = mario_y
    ram[0xB5] = 1
    ram[0x0E] = 8
    ram[0x725], ram[0x726] = 2, 0  # next column to load: 32, so columns 0..31 are current
    for col in range(32):
        set_tile(ram, col, 11, 0x54)
        set_tile(ram, col, 12, 0x54)
    return ram


def set_tile(ram: np.ndarray, col: int, row: int, metatile: int) -> None:
    ram[0x500 + ((col // 16) % 2) * 0xD0 + row * 16 + col % 16] = metatile


def test_mario_fields_and_signed_speed():
    ram = level_ram(mario_x=300, mario_y=150)
    ram[0x756] = 2
    ram[0x1D] = 1
    ram[0x57] = 0xE8  # -24
    ram[0x9F] = 0xFC  # -4
    ram[0x33] = 2
    mario = mr.decode(ram).mario
    assert (mario.x, mario.y, mario.power, mario.on_ground) == (300, 150, "fire", False)
    assert (mario.x_speed, mario.y_speed, mario.facing) == (-24, -4, "left")
    assert mario.column == 19
    assert mario.feet_row == 9


def test_bcd_counters():
    ram = level_ram()
    ram[0x7DE:0x7E4] = [0, 1, 2, 3, 5, 0]
    ram[0x7ED:0x7EF] = [4, 2]
    ram[0x7F8:0x7FB] = [3, 0, 7]
    ram[0x75A] = 2
    ram[0x75F], ram[0x75C] = 3, 1
    view = mr.decode(ram)
    assert (view.score, view.coins, view.time, view.lives) == (12350, 42, 307, 2)
    assert (view.world, view.stage) == (4, 2)


def test_enemies_filtered_named_and_sorted():
    ram = level_ram(mario_x=160)
    # slot 0: goomba 64 px ahead on the ground; slot 1: koopa behind; slot 2: off screen
    # (x far right); slot 3: below the screen; slot 4: a platform (not hostile)
    for slot, (type_id, x, y, on) in enumerate(
        [
            (0x06, 224, 184, 1),
            (0x00, 140, 176, 1),
            (0x06, 700, 184, 1),
            (0x06, 200, 184, 2),
            (0x26, 180, 100, 1),
        ]
    ):
        ram[0x0F + slot] = 1
        ram[0x16 + slot] = type_id
        ram[0x6E + slot], ram[0x87 + slot] = divmod(x, 256)
        ram[0xCF + slot] = y
        ram[0xB6 + slot] = on
    enemies = mr.decode(ram).enemies
    assert [(e.slot, e.name, e.hostile, e.dx, e.dy) for e in enemies] == [
        (1, "green koopa", True, -20, 0),  # ties on distance go by slot
        (4, "platform", False, 20, 76),
        (0, "goomba", True, 64, -8),
    ]


def test_block_buffer_ring_is_read_in_level_order():
    ram = level_ram()
    ram[0x725], ram[0x726] = 2, 8  # frontier column 40: columns 8..39 are current
    set_tile(ram, 35, 3, 0xC0)  # level column 35 lives in ring column 3 (screen 0)
    set_tile(ram, 3, 4, 0x51)  # level column 3 and 35 share ring slot 3
    view = mr.decode(ram)
    assert view.first_column == 8
    assert view.tiles.shape == (13, 32)
    assert view.class_at(35, 3) == mr.QUESTION
    assert view.class_at(35, 4) == mr.BRICK  # ring column 3 holds level column 35 now
    assert view.class_at(3, 4) == mr.EMPTY  # no longer loaded


def test_tile_classes():
    expected = {
        0x00: mr.EMPTY,
        0x54: mr.SOLID,
        0x51: mr.BRICK,
        0xC0: mr.QUESTION,
        0xC1: mr.QUESTION,
        0x10: mr.PIPE,
        0x15: mr.PIPE,
        0xC2: mr.COIN,
        0x25: mr.CLIMB,
        0x61: mr.SOLID,
        0xC4: mr.SOLID,
        0x5F: mr.EMPTY,
    }
    assert {tile: mr.tile_class(tile) for tile in expected} == expected


def crafted_level() -> np.ndarray:
    ram = level_ram(mario_x=160)  # column 10, standing on row 11
    for col, rows in ((15, (9, 10)), (16, (9, 10))):
        for row in rows:
            top = row == 9
            set_tile(
                ram, col, row, (0x10 if top else 0x14) if col == 15 else (0x11 if top else 0x15)
            )
    for col in (20, 21, 22):
        set_tile(ram, col, 11, 0)
        set_tile(ram, col, 12, 0)
    set_tile(ram, 25, 10, 0x61)
    set_tile(ram, 26, 10, 0x61)
    set_tile(ram, 26, 9, 0x61)
    set_tile(ram, 12, 7, 0xC0)
    set_tile(ram, 13, 7, 0x51)
    set_tile(ram, 14, 7, 0x51)
    return ram


def test_scan_reports_pipe_gap_stairs_and_blocks_with_distances():
    view = mr.decode(crafted_level())
    found = {(f.kind, f.column): f for f in mf.scan(view)}
    pipe = found[("pipe", 15)]
    assert (pipe.distance, pipe.gap_px, pipe.height, pipe.width) == (5, 64, 2, 2)
    gap = found[("gap", 20)]
    assert (gap.distance, gap.gap_px, gap.width, gap.open_ended) == (10, 144, 3, False)
    stairs = found[("stairs", 25)]
    assert (stairs.distance, stairs.width, stairs.height) == (15, 2, 2)
    assert (found[("question blocks", 12)].height, found[("question blocks", 12)].distance) == (
        4,
        2,
    )
    assert found[("bricks", 13)].width == 2
    assert ("wall", 16) not in found  # the pipe's right half is part of the pipe


def test_predicates_exact():
    ram = crafted_level()
    ram[0x0F], ram[0x16], ram[0x87], ram[0xCF], ram[0xB6] = 1, 0x06, 200, 184, 1
    view = mr.decode(ram)
    predicates = mf.predicates(view, mf.scan(view))
    assert predicates == {
        "on_ground": True,
        "airborne": False,
        "moving_right": False,
        "power": "small",
        "powered_up": False,
        "enemy_ahead": True,
        "enemy_close_ahead": True,
        "enemy_ahead_px": 40,
        "enemy_ahead_dy": -8,
        "enemy_close_behind": False,
        "gap_ahead": False,
        "gap_distance_px": 144,
        "gap_width": 3,
        "pipe_ahead": False,
        "pipe_distance_px": 64,
        "pipe_height": 2,
        "wall_ahead": False,
        "wall_distance_px": 224,
        "wall_height": 2,
        "question_block_above": False,
        "flagpole_visible": False,
        "progress_bucket": 0,
        "time_low": True,
    }


def test_grid_layout_and_text():
    ram = crafted_level()
    ram[0x0F], ram[0x16], ram[0x87], ram[0xCF], ram[0xB6] = 1, 0x06, 200, 184, 1
    view = mr.decode(ram)
    grid = view.grid()
    assert grid.shape == (13, 16) and grid.dtype == np.int8
    assert grid[10, 4] == mr.MARIO  # Mario's column is 4 of 16
    assert grid[10, 7] == mr.ENEMY  # goomba at x=200 -> column 13 = 4 + 3
    assert grid[9, 9] == mr.PIPE and grid[7, 6] == mr.QUESTION
    assert list(grid[11, 13:16]) == [mr.SOLID, mr.EMPTY, mr.EMPTY]  # the pit starts at column 20
    rows = mf.map_lines(grid.tolist())
    assert rows[10] == "....M..E.PP....."
    text = mf.describe(view, mf.scan(view), grid.tolist())
    assert "goomba: dx=+40 (2.5 tiles), dy=-8" in text
    assert "pipe 5 tiles ahead (64 px), 2 tiles tall" in text
    assert "gap/pit 10 tiles ahead (144 px), 3 tiles wide" in text


def test_decode_rejects_wrong_ram():
    with pytest.raises(ValueError, match="2048"):
        mr.decode(np.zeros(100, dtype=np.uint8))


# The adapter's dependency error runs without the extra, so it is tested here.
def test_missing_extra_names_what_to_install(monkeypatch):
    from cosplay_envs.mario import env as mario_env

    monkeypatch.setitem(sys.modules, "gym_super_mario_bros", None)
    with pytest.raises(DependencyNotInstalled, match=r'pip install "cosplay\[mario\]"'):
        mario_env.SuperMarioEnv()


def test_old_python_names_what_to_install(monkeypatch):
    from cosplay_envs.mario import env as mario_env

    class Version(tuple):
        major, minor = 3, 12

    fake = types.SimpleNamespace(version_info=Version((3, 12, 1)))
    monkeypatch.setattr(mario_env, "sys", fake)
    with pytest.raises(DependencyNotInstalled, match=r"Python >= 3\.13\); this is Python 3\.12"):
        mario_env.SuperMarioEnv()


def airborne_level() -> np.ndarray:
    """The crafted level with a wall, a coin, two enemies and a big Mario rising mid-jump."""
    ram = crafted_level()
    set_tile(ram, 18, 10, 0x62)  # a two-tile wall on the ground
    set_tile(ram, 18, 9, 0x62)
    set_tile(ram, 13, 4, 0xC2)  # a coin above the bricks
    ram[0x0F], ram[0x16], ram[0x87], ram[0xCF], ram[0xB6] = 1, 0x06, 200, 184, 1  # goomba
    ram[0x10], ram[0x17], ram[0x88], ram[0xD0], ram[0xB7] = 1, 0x00, 130, 176, 1  # koopa
    ram[0x1D], ram[0x9F], ram[0xCE], ram[0x57], ram[0x756] = 1, 0xFC, 150, 20, 1
    ram[0x7DE:0x7E4] = [0, 0, 1, 2, 0, 0]
    ram[0x7ED:0x7EF] = [0, 3]
    ram[0x7F8:0x7FB] = [3, 5, 1]
    ram[0x75A] = 2
    return ram


def test_text_names_every_element_of_the_view():
    view = mr.decode(airborne_level())
    text = mf.describe(view, mf.scan(view), view.grid().tolist())
    assert text.splitlines()[:15] == [
        "Super Mario Bros 1-1",
        "Mario: x=160 (level px), y=150 (screen px), big, airborne (rising), speed +20, "
        "facing right",
        "Status: score 1200, coins 3, time 351, lives 2",
        "Enemies on screen (dx ahead, dy above Mario, in px):",
        "  green koopa: dx=-30 (-1.9 tiles), dy=-26",
        "  goomba: dx=+40 (2.5 tiles), dy=-34",
        "Terrain ahead:",
        "  question blocks 2 tiles ahead (16 px), 4 tiles up",
        "  bricks x2 3 tiles ahead (32 px), 4 tiles up",
        "  coins 3 tiles ahead (32 px), 7 tiles up",
        "  pipe 5 tiles ahead (64 px), 2 tiles tall",
        "  wall 8 tiles ahead (112 px), 1 column, up to 2 tiles tall",
        "  gap/pit 10 tiles ahead (144 px), 3 tiles wide",
        "  stairs 15 tiles ahead (224 px), 2 columns, up to 2 tiles tall",
        "Map (M Mario, E enemy, # solid, B brick, ? question, P pipe, o coin, | pole):",
    ]
    assert text.splitlines()[15 + 7 : 15 + 11] == [
        "  ....M.?BB.......",  # big Mario spans two rows; blocks at his head are not a wall
        "  ....M...........",
        "  .........PP.#...",
        "  ..E....E.PP.#...",
    ]


def test_airborne_predicates_measure_from_the_landing_surface():
    view = mr.decode(airborne_level())
    predicates = mf.predicates(view, mf.scan(view))
    assert (predicates["on_ground"], predicates["airborne"], predicates["powered_up"]) == (
        False,
        True,
        True,
    )
    assert (predicates["wall_distance_px"], predicates["wall_height"]) == (112, 2)
    assert predicates["enemy_close_behind"] and not predicates["enemy_close_ahead"]


def test_reward_parts_every_term_exact():
    counters = {"x_max": 100, "coins": 98, "time": 300, "flag": False}
    assert mf.reward_parts(counters, 112, 98, 300, False, 4) == {
        "progress": 12.0,
        "coins": 0.0,
        "time": 0.0,
        "flag": 0.0,
    }
    # Walking back earns nothing; two coins across the 99 -> 0 wrap; the clock ticks once.
    assert mf.reward_parts(counters, 90, 0, 299, False, 4) == {
        "progress": 0.0,
        "coins": 10.0,
        "time": -1.0,
        "flag": 0.0,
    }
    # A jump of more than 8 px per frame is a warp: no progress, but the new maximum is kept.
    assert mf.reward_parts(counters, 200, 0, 299, True, 4)["progress"] == 0.0
    assert counters == {"x_max": 200, "coins": 0, "time": 299, "flag": True}
    # The flag pays once; later steps still at the flag earn nothing more.
    assert mf.reward_parts({**counters, "flag": False}, 200, 0, 299, True, 4)["flag"] == 50.0
    assert mf.reward_parts(counters, 201, 0, 299, True, 4) == {
        "progress": 1.0,
        "coins": 0.0,
        "time": 0.0,
        "flag": 0.0,
    }
