"""Super Mario Bros terrain features, predicates and the text view, from a decoded RAM view.

:mod:`cosplay_envs.mario.ram` turns RAM into symbols (Mario, enemies, the loaded
block-buffer columns); this module reads those symbols the way a player would: the gaps, pipes,
walls, blocks and coins ahead of Mario with their distances and sizes, a flat dict of
predicates for the skill bank, the text an LLM plays from, and the reward terms of a step. It
is pure and deterministic.

Distances are given two ways: ``distance`` in tile columns from Mario's column, and ``gap_px``,
the pixels between Mario's right edge and the feature's left edge (what a jump is timed on).
Pipes, walls and stairs report their own height in tiles (floor excluded); blocks and coins
report how many rows they are above the surface Mario stands on (or will land on:
:func:`surface_row`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosplay_envs.mario import ram as ram_map
from cosplay_envs.mario.ram import RamView

__all__ = [
    "COIN_REWARD",
    "ENEMY_CLOSE_PX",
    "FLAG_REWARD",
    "MAX_PROGRESS_PER_FRAME",
    "NEAR_TILES",
    "Feature",
    "describe",
    "map_lines",
    "predicates",
    "reward_parts",
    "scan",
]

#: A hostile enemy at most this many pixels ahead (and within a tile of height) is "close".
ENEMY_CLOSE_PX = 48
#: Terrain predicates (gap/pipe/wall ahead) look this many tile columns ahead.
NEAR_TILES = 4
COIN_REWARD = 5.0  #: reward per coin collected
FLAG_REWARD = 50.0  #: reward for reaching the flag, once
MAX_PROGRESS_PER_FRAME = 8  #: larger x jumps (pipes, area changes) earn no progress reward

_MAP_CHARS = {
    ram_map.EMPTY: ".",
    ram_map.SOLID: "#",
    ram_map.BRICK: "B",
    ram_map.QUESTION: "?",
    ram_map.PIPE: "P",
    ram_map.COIN: "o",
    ram_map.CLIMB: "|",
    ram_map.ENEMY: "E",
    ram_map.MARIO: "M",
}
_PIPE_TOP_IDS = (0x10, 0x12, 0x6B)  # top-left ends of upward pipes
_BLOCKING_CODES = (ram_map.SOLID, ram_map.BRICK, ram_map.QUESTION, ram_map.PIPE)
_GROUND = 0x54  # the overworld/underground floor metatile: not counted in wall heights
_BLOCK_KINDS = {ram_map.BRICK: "bricks", ram_map.QUESTION: "question blocks", ram_map.COIN: "coins"}


@dataclass(frozen=True)
class Feature:
    """One thing in the terrain near Mario."""

    kind: str  #: "gap", "pipe", "wall", "stairs", "flagpole", "bricks", "question blocks", "coins"
    column: int  #: level tile column of its left edge
    distance: int  #: tile columns from Mario's column (0 = under or beside him)
    gap_px: int  #: pixels from Mario's right edge to its left edge (negative once reached)
    width: int  #: tile columns it spans
    height: int  #: pipe/wall/stairs: own height in tiles; blocks: rows above :func:`surface_row`
    open_ended: bool = False  #: it continues past the columns loaded so far


def _runs(columns: list[int]) -> list[tuple[int, int]]:
    """Group sorted columns into ``(first, width)`` runs of consecutive columns."""
    runs: list[tuple[int, int]] = []
    for col in columns:
        if runs and runs[-1][0] + runs[-1][1] == col:
            runs[-1] = (runs[-1][0], runs[-1][1] + 1)
        else:
            runs.append((col, 1))
    return runs


def surface_row(view: RamView) -> int:
    """Row of the surface heights are measured from: where Mario stands, or will land.

    On the ground it is the row under his feet; in the air, the first blocking row below him in
    his column (or the usual ground row 11 over a pit), so heights do not drift during a jump.
    """
    mario = view.mario
    feet = min(max(mario.feet_row, 0), ram_map.ROWS - 1)
    if mario.on_ground:
        return feet
    for row in range(feet, ram_map.ROWS):
        if ram_map.is_blocking(view.class_at(mario.column, row)):
            return row
    return ram_map.ROWS - 2


def scan(view: RamView) -> tuple[Feature, ...]:
    """Every terrain feature from one column behind Mario to the last loaded column."""
    mario = view.mario
    first, classes, tiles = view.first_column, view.classes, view.tiles
    last = first + classes.shape[1]  # exclusive
    start = max(mario.column - 1, first)
    if start >= last:
        return ()
    surface = surface_row(view)
    # A wall or stair is what stands on the surface Mario runs on (or will land on), so the
    # row checked is the one just above it: blocks floating at head height, or terrain below
    # a jumping Mario, are not walls (the blocks are still reported, with their height).
    body_row = max(surface - 1, 0)
    left_edge = mario.x + 16

    def feature(kind: str, col: int, width: int, height: int, open_end: bool = False) -> Feature:
        return Feature(kind, col, col - mario.column, col * 16 - left_edge, width, height, open_end)

    found: list[Feature] = []
    bottom = ram_map.ROWS - 1
    pits = (
        start + (~np.isin(classes[bottom, start - first :], _BLOCKING_CODES)).nonzero()[0]
    ).tolist()
    for col, width in _runs(pits):
        found.append(feature("gap", col, width, 0, col + width >= last))

    window = slice(start - first, last - first)
    pipe_tops = np.isin(tiles, _PIPE_TOP_IDS)
    blocking = np.isin(classes, _BLOCKING_CODES)
    walls: list[tuple[int, str, int]] = []
    for col in range(start, last):
        index = col - first
        pipe_rows = pipe_tops[:, index].nonzero()[0]
        if pipe_rows.size:
            pipe_top = int(pipe_rows[0])
            length = 0
            while pipe_top + length < ram_map.ROWS and (
                int(classes[pipe_top + length, index]) == ram_map.PIPE
            ):
                length += 1
            found.append(feature("pipe", col, 2, length))
            continue
        if col <= mario.column or not blocking[body_row, index]:
            continue
        if int(classes[body_row, index]) == ram_map.PIPE:
            continue  # the right half of a pipe already reported
        top = body_row
        while top > 0 and ram_map.is_blocking(int(classes[top - 1, index])):
            top -= 1
        kind = "stairs" if int(tiles[body_row, index]) == 0x61 else "wall"
        height = 0
        while (
            top + height < ram_map.ROWS
            and ram_map.is_blocking(int(classes[top + height, index]))
            and int(tiles[top + height, index]) != _GROUND
        ):
            height += 1
        walls.append((col, kind, max(height, 1)))
    for col, width in _runs([c for c, _, _ in walls]):
        heights = [h for c, _, h in walls if col <= c < col + width]
        kind = next(k for c, k, _ in walls if c == col)
        found.append(feature(kind, col, width, max(heights)))

    for code, kind in _BLOCK_KINDS.items():
        rows, cols = (classes[:, window] == code).nonzero()
        for row in sorted(set(rows.tolist())):
            in_row = (cols[rows == row] + start).tolist()
            for col, width in _runs(in_row):
                found.append(feature(kind, col, width, surface - row))
    poles = (np.isin(tiles[:, window], (0x24, 0x25)).any(axis=0).nonzero()[0] + start).tolist()
    if poles:
        found.append(feature("flagpole", poles[0], 1, 0))
    return tuple(sorted(found, key=lambda f: (f.column, f.kind, f.height)))


def _nearest(features: tuple[Feature, ...], kinds: tuple[str, ...]) -> Feature | None:
    ahead = [f for f in features if f.kind in kinds and f.distance + f.width > 0]
    return min(ahead, key=lambda f: f.column) if ahead else None


def predicates(view: RamView, features: tuple[Feature, ...]) -> dict[str, bool | int | str]:
    """The symbolic facts the skill bank learns contracts over (documented in the env card)."""
    mario = view.mario
    hostile_ahead = [e for e in view.enemies if e.hostile and e.dx > 0]
    nearest = min(hostile_ahead, key=lambda e: e.dx, default=None)
    close = [e for e in hostile_ahead if e.dx <= ENEMY_CLOSE_PX and abs(e.dy) <= 24]
    gap = _nearest(features, ("gap",))
    pipe = _nearest(features, ("pipe",))
    wall = _nearest(features, ("wall", "stairs"))
    question_above = any(
        f.kind == "question blocks"
        and f.column - 1 <= mario.column <= f.column + f.width
        and f.height > 0
        for f in features
    )

    def near(feature: Feature | None) -> bool:
        return feature is not None and feature.distance <= NEAR_TILES

    return {
        "on_ground": mario.on_ground,
        "airborne": not mario.on_ground,
        "moving_right": mario.x_speed > 0,
        "power": mario.power,
        "powered_up": mario.power != "small",
        "enemy_ahead": bool(hostile_ahead),
        "enemy_close_ahead": bool(close),
        "enemy_ahead_px": nearest.dx if nearest else -1,
        "enemy_ahead_dy": nearest.dy if nearest else 0,
        "enemy_close_behind": any(e.hostile and -32 <= e.dx <= 0 for e in view.enemies),
        "gap_ahead": near(gap),
        "gap_distance_px": max(gap.gap_px, 0) if gap else -1,
        "gap_width": gap.width if gap else 0,
        "pipe_ahead": near(pipe),
        "pipe_distance_px": max(pipe.gap_px, 0) if pipe else -1,
        "pipe_height": pipe.height if pipe else 0,
        "wall_ahead": near(wall),
        "wall_distance_px": max(wall.gap_px, 0) if wall else -1,
        "wall_height": wall.height if wall else 0,
        "question_block_above": question_above,
        "flagpole_visible": any(f.kind == "flagpole" for f in features),
        "progress_bucket": mario.x // 256,
        "time_low": view.time < 100,
    }


def map_lines(grid_codes: list[list[int]]) -> list[str]:
    """ASCII rows of the numeric grid (legend in the env card)."""
    return ["".join(_MAP_CHARS.get(code, "?") for code in row) for row in grid_codes]


def _tiles(px: int) -> str:
    return f"{px / 16:.1f}"


def _describe_feature(f: Feature) -> str:
    where = f"{f.distance} tiles ahead ({f.gap_px} px)" if f.distance > 0 else "here"
    if f.kind == "gap":
        more = "+" if f.open_ended else ""
        return f"gap/pit {where}, {f.width}{more} tiles wide"
    if f.kind == "pipe":
        return f"pipe {where}, {f.height} tiles tall"
    if f.kind in ("wall", "stairs"):
        columns = f"{f.width} column" + ("s" if f.width > 1 else "")
        return f"{f.kind} {where}, {columns}, up to {f.height} tiles tall"
    if f.kind == "flagpole":
        return f"flagpole {where}"
    span = f"x{f.width} " if f.width > 1 else ""
    return f"{f.kind} {span}{where}, {f.height} tiles up"


def describe(view: RamView, features: tuple[Feature, ...], grid_codes: list[list[int]]) -> str:
    """The text observation: what an LLM needs to play (format in the env card)."""
    mario = view.mario
    rising = "rising" if mario.y_speed < 0 else "falling"
    motion = "on ground" if mario.on_ground else f"airborne ({rising})"
    lines = [
        f"Super Mario Bros {view.world}-{view.stage}",
        f"Mario: x={mario.x} (level px), y={mario.y} (screen px), {mario.power}, {motion},"
        f" speed {mario.x_speed:+d}, facing {mario.facing}",
        f"Status: score {view.score}, coins {view.coins}, time {view.time}, lives {view.lives}",
    ]
    lines.append("Enemies on screen (dx ahead, dy above Mario, in px):")
    shown = list(view.enemies) + ([view.item] if view.item is not None else [])
    if not shown:
        lines.append("  none")
    for enemy in shown:
        tag = "" if enemy.hostile else " (harmless)"
        lines.append(
            f"  {enemy.name}{tag}: dx={enemy.dx:+d} ({_tiles(enemy.dx)} tiles), dy={enemy.dy:+d}"
        )
    lines.append("Terrain ahead:")
    described = [_describe_feature(f) for f in features if f.distance + f.width > 0]
    lines.extend(f"  {text}" for text in described or ["flat ground"])
    lines.append("Map (M Mario, E enemy, # solid, B brick, ? question, P pipe, o coin, | pole):")
    lines.extend(f"  {row}" for row in map_lines(grid_codes))
    return "\n".join(lines)


def reward_parts(
    counters: dict[str, int | bool], x: int, coins: int, clock: int, flag_now: bool, frames: int
) -> dict[str, float]:
    """Reward parts of one step; updates ``counters`` (``x_max``, ``coins``, ``time``, ``flag``).

    Kept pure (no emulator) so every term can be unit-tested with exact values. ``progress``
    counts only a *new* maximum x, so walking back and forth earns nothing twice; a gain above
    ``MAX_PROGRESS_PER_FRAME * frames`` is a teleport (pipe, area change), not running. The coin
    counter wraps at 100 (the game trades 100 coins for a life), hence the modulo.
    """
    gain = x - int(counters["x_max"])
    progress = float(gain) if 0 < gain <= MAX_PROGRESS_PER_FRAME * frames else 0.0
    coin_reward = COIN_REWARD * ((coins - int(counters["coins"])) % 100)
    time_reward = float(min(clock - int(counters["time"]), 0))
    flag = FLAG_REWARD if flag_now and not counters["flag"] else 0.0
    counters.update(
        x_max=max(int(counters["x_max"]), x),
        coins=coins,
        time=clock,
        flag=bool(counters["flag"] or flag_now),
    )
    return {"progress": progress, "coins": coin_reward, "time": time_reward, "flag": flag}
