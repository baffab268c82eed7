"""Super Mario Bros (NES) RAM decoding: Mario, enemies and terrain as symbols.

The Mario env does not look at pixels. Everything an agent needs is in the console's 2 KiB of
work RAM, which the emulator exposes as a ``uint8`` array: Mario's position and power state,
five enemy slots, and the *block buffer* at ``0x500-0x69F`` that the game itself uses for
collisions (two screens of 13 rows x 16 columns of 16-pixel metatiles, column = level tile
column mod 32). Reading the game's own collision data gives an exact description of pits,
pipes and blocks, which template matching on frames (as other harnesses do) cannot.

This module is pure: it takes a RAM array and returns frozen dataclasses, so it can be
unit-tested with crafted RAM and never imports the emulator. Coordinates:

* ``x`` is the level position in pixels of the left edge of a 16-pixel box; tile column
  ``(x + 8) // 16`` is the column the box is mostly in.
* ``y`` is the screen position in pixels from the top of the lower 16-pixel box (big Mario
  extends one tile above it). The block-buffer row of a pixel ``py`` is ``py // 16 - 1``, so
  a standing Mario (``y == 176``) occupies row 10 and stands on row 11.

Metatile ids follow the game's tables (palette in the two high bits); see :data:`TILE_CLASS`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "COLS",
    "ENEMY_NAMES",
    "GRID_CODES",
    "ROWS",
    "TILE_CLASS",
    "Enemy",
    "Mario",
    "RamView",
    "bcd",
    "decode",
    "tile_class",
]

ROWS = 13  #: rows of the block buffer (screen rows below the status bar)
COLS = 32  #: columns held by the block buffer (two screens of 16)

# Grid codes of the numeric observation (and of the terrain classes below 7).
EMPTY, SOLID, BRICK, QUESTION, PIPE, COIN, CLIMB, ENEMY, MARIO = range(9)
#: Code -> meaning of the numeric tile grid, documented in the env card.
GRID_CODES: dict[int, str] = {
    EMPTY: "empty (or not loaded yet)",
    SOLID: "solid: ground, stair block, used block, wall",
    BRICK: "brick",
    QUESTION: "question block",
    PIPE: "pipe",
    COIN: "coin",
    CLIMB: "flagpole or vine",
    ENEMY: "enemy",
    MARIO: "Mario",
}
_BLOCKING = (SOLID, BRICK, QUESTION, PIPE)


def _build_tile_classes() -> np.ndarray:
    """Map every metatile id to a grid code (scenery and hidden blocks count as empty)."""
    table = np.zeros(256, dtype=np.int8)
    table[0x10:0x16] = PIPE  # vertical pipe ends and shafts
    table[0x16:0x1C] = SOLID  # tree ledges, mushroom platforms
    table[0x1C:0x22] = PIPE  # sideways pipe
    table[0x23] = SOLID  # block being bumped
    table[0x24:0x27] = CLIMB  # flagpole ball, flagpole shaft, vine
    table[0x51:0x5F] = BRICK  # breakable and item bricks
    table[0x54] = SOLID  # cracked rock: the overworld ground
    table[0x61:0x67] = SOLID  # stair block, wall, bridge, bullet-bill cannon
    table[0x68:0x6B] = SOLID  # half bricks, green rock
    table[0x6B:0x6D] = PIPE  # underwater pipe
    table[0x6D] = CLIMB  # residual flag ball
    table[0x88:0x8A] = SOLID  # cloud terrain, Bowser's bridge
    table[0xC0:0xC2] = QUESTION
    table[0xC2:0xC4] = COIN
    table[0xC4] = SOLID  # empty (used) block
    table[0xC5] = CLIMB  # Bowser's axe: touch it
    return table


#: Metatile id -> grid code lookup table (``uint8`` index).
TILE_CLASS: np.ndarray = _build_tile_classes()
_PIPE_TOPS = frozenset({0x10, 0x12, 0x6B})

#: Enemy type byte -> name (the game's own object ids).
ENEMY_NAMES: dict[int, str] = {
    0x00: "green koopa",
    0x01: "red koopa",
    0x02: "buzzy beetle",
    0x03: "red koopa",
    0x04: "green koopa",
    0x05: "hammer bro",
    0x06: "goomba",
    0x07: "blooper",
    0x08: "bullet bill",
    0x09: "yellow paratroopa",
    0x0A: "grey cheep-cheep",
    0x0B: "red cheep-cheep",
    0x0C: "podoboo",
    0x0D: "piranha plant",
    0x0E: "green paratroopa",
    0x0F: "red paratroopa",
    0x10: "green paratroopa",
    0x11: "lakitu",
    0x12: "spiny",
    0x14: "flying cheep-cheep",
    0x15: "bowser flame",
    0x1B: "fire bar",
    0x1C: "fire bar",
    0x1D: "fire bar",
    0x1E: "fire bar",
    0x1F: "fire bar",
    0x2D: "bowser",
}
#: Object ids that are not hostile (platforms, flags, springs): reported, never "enemies".
OBJECT_NAMES: dict[int, str] = {
    **{k: "platform" for k in range(0x24, 0x2D)},
    0x2F: "vine",
    0x30: "flag",
    0x31: "castle flag",
    0x32: "jumpspring",
    0x33: "bullet bill cannon",
    0x34: "warp zone",
    0x35: "toad",
}
_POWERUP_NAMES = ("mushroom", "fire flower", "star", "1-up mushroom")


def tile_class(metatile: int) -> int:
    """Grid code of one metatile id."""
    return int(TILE_CLASS[metatile & 0xFF])


def bcd(ram: np.ndarray, address: int, length: int) -> int:
    """Decimal number stored one digit per byte (score, coins, time), as the game keeps them."""
    value = 0
    for digit in ram[address : address + length].tolist():
        value = value * 10 + digit
    return value


@dataclass(frozen=True)
class Mario:
    """Mario's state read from RAM."""

    x: int  #: level x in pixels
    y: int  #: screen y in pixels (top of the lower 16-pixel box)
    y_screen: int  #: 1 on screen; 0 above it; >1 below it (falling into a pit)
    power: str  #: "small", "big" or "fire"
    on_ground: bool
    x_speed: int  #: signed horizontal speed (walking tops out at 24, running at 40)
    y_speed: int  #: signed vertical speed (negative = rising)
    facing: str  #: "right" or "left"
    state: int  #: player state byte (8 = normal control, 11 = dying, 6 = dead)

    @property
    def column(self) -> int:
        """Level tile column Mario is mostly in."""
        return (self.x + 8) // 16

    @property
    def feet_row(self) -> int:
        """Block-buffer row directly under Mario's feet (11 when standing on 1-1's ground)."""
        return (self.y + 16) // 16 - 1


@dataclass(frozen=True)
class Enemy:
    """One occupied enemy slot on screen, relative to Mario."""

    slot: int
    type_id: int
    name: str
    hostile: bool
    x: int
    y: int
    dx: int  #: pixels ahead of Mario (negative = behind)
    dy: int  #: pixels above Mario (negative = below)


@dataclass(frozen=True)
class RamView:
    """Everything the env reports, decoded from one RAM snapshot."""

    mario: Mario
    enemies: tuple[Enemy, ...]
    item: Enemy | None  #: a power-up that has come out of a block, if any
    first_column: int  #: level tile column of ``tiles[:, 0]``
    tiles: np.ndarray  #: raw metatile ids of the loaded columns, shape (13, n), level order
    classes: np.ndarray  #: :data:`TILE_CLASS` of ``tiles``
    screen_left: int  #: level x of the screen's left edge
    world: int
    stage: int
    score: int
    coins: int
    time: int
    lives: int

    def class_at(self, column: int, row: int) -> int:
        """Grid code at a level tile column (``EMPTY`` where the buffer has no data)."""
        index = column - self.first_column
        if not 0 <= index < self.classes.shape[1] or not 0 <= row < ROWS:
            return EMPTY
        return int(self.classes[row, index])

    def grid(self, behind: int = 4, width: int = 16) -> np.ndarray:
        """The numeric observation: ``(13, width)`` grid codes, Mario's column at ``behind``.

        Columns come from the block buffer; enemies and Mario are stamped on top (Mario last).
        """
        start = self.mario.column - behind
        out = np.zeros((ROWS, width), dtype=np.int8)
        lo = max(start, self.first_column)
        hi = min(start + width, self.first_column + self.classes.shape[1])
        if hi > lo:
            out[:, lo - start : hi - start] = self.classes[
                :, lo - self.first_column : hi - self.first_column
            ]
        for enemy in self.enemies:
            if enemy.hostile:
                _stamp(out, (enemy.x + 8) // 16 - start, enemy.y // 16 - 1, ENEMY)
        mario = self.mario
        top = mario.y // 16 - (2 if mario.power != "small" else 1)
        for row in range(top, mario.y // 16):
            _stamp(out, behind, row, MARIO)
        return out


def _stamp(grid: np.ndarray, col: int, row: int, code: int) -> None:
    if 0 <= row < grid.shape[0] and 0 <= col < grid.shape[1]:
        grid[row, col] = code


def _signed(byte: int) -> int:
    return byte - 256 if byte > 127 else byte


def decode_mario(ram: np.ndarray) -> Mario:
    """Mario's position, power and motion."""
    power = int(ram[0x756])
    return Mario(
        x=int(ram[0x6D]) * 256 + int(ram[0x86]),
        y=int(ram[0xCE]),
        y_screen=int(ram[0xB5]),
        power=("small", "big", "fire")[min(power, 2)],
        on_ground=int(ram[0x1D]) == 0,
        x_speed=_signed(int(ram[0x57])),
        y_speed=_signed(int(ram[0x9F])),
        facing="left" if int(ram[0x33]) == 2 else "right",
        state=int(ram[0x0E]),
    )


def decode_enemies(ram: np.ndarray, mario: Mario, screen_left: int) -> tuple[Enemy, ...]:
    """Occupied enemy slots (0-4) that are on screen, nearest first."""
    found = []
    for slot in range(5):
        if not ram[0x0F + slot] or int(ram[0xB6 + slot]) != 1:
            continue
        x = int(ram[0x6E + slot]) * 256 + int(ram[0x87 + slot])
        if not screen_left - 16 <= x <= screen_left + 256:
            continue
        type_id = int(ram[0x16 + slot])
        y = int(ram[0xCF + slot])
        hostile = type_id in ENEMY_NAMES
        name = ENEMY_NAMES.get(type_id) or OBJECT_NAMES.get(type_id, f"object 0x{type_id:02x}")
        found.append(Enemy(slot, type_id, name, hostile, x, y, x - mario.x, mario.y - y))
    return tuple(sorted(found, key=lambda e: (abs(e.dx), e.slot)))


def decode_item(ram: np.ndarray, mario: Mario) -> Enemy | None:
    """The power-up object (slot 5), if one is out."""
    if not ram[0x14] or int(ram[0xBB]) != 1:
        return None
    x = int(ram[0x73]) * 256 + int(ram[0x8C])
    y = int(ram[0xD4])
    name = _POWERUP_NAMES[int(ram[0x39]) & 3]
    return Enemy(5, int(ram[0x1B]), name, False, x, y, x - mario.x, mario.y - y)


def loaded_tiles(ram: np.ndarray) -> tuple[int, np.ndarray]:
    """Level-ordered metatiles of the columns the game has loaded into the block buffer.

    The game writes level columns into the ring buffer ahead of the screen; the next column it
    will write is at page ``0x725``, column ``0x726``. The 32 columns before it are current.
    Returns the first level column and a ``(13, n)`` ``uint8`` array.
    """
    frontier = int(ram[0x725]) * 16 + int(ram[0x726])
    first = max(frontier - COLS, 0)
    buffer = ram[0x500:0x6A0].reshape(2, ROWS, 16)
    ring = np.concatenate((buffer[0], buffer[1]), axis=1)  # (13, 32): column = level col % 32
    order = np.arange(first, frontier) % COLS
    return first, ring[:, order]


def decode(ram: np.ndarray) -> RamView:
    """Decode one RAM snapshot (a ``uint8`` array of at least 2048 bytes)."""
    if ram.dtype != np.uint8 or ram.shape[0] < 0x800:
        raise ValueError(f"expected a uint8 RAM array of 2048 bytes, got {ram.dtype} {ram.shape}")
    mario = decode_mario(ram)
    screen_left = int(ram[0x71A]) * 256 + int(ram[0x71C])
    first, tiles = loaded_tiles(ram)
    return RamView(
        mario=mario,
        enemies=decode_enemies(ram, mario, screen_left),
        item=decode_item(ram, mario),
        first_column=first,
        tiles=tiles,
        classes=TILE_CLASS[tiles],
        screen_left=screen_left,
        world=int(ram[0x75F]) + 1,
        stage=int(ram[0x75C]) + 1,
        score=bcd(ram, 0x7DE, 6),
        coins=bcd(ram, 0x7ED, 2),
        time=bcd(ram, 0x7F8, 3),
        lives=int(ram[0x75A]),
    )


def is_blocking(code: int) -> bool:
    """Whether a grid code stops Mario (he can stand on it and cannot walk through it)."""
    return code in _BLOCKING


def is_pipe_top(metatile: int) -> bool:
    """Whether a metatile is the top-left end of an upward pipe."""
    return metatile in _PIPE_TOPS
