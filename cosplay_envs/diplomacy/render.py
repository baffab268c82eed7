"""``rgb_array`` frames for Diplomacy: a schematic map of the standard board, drawn with numpy.

Same approach as :mod:`cosplay_envs.render` (no fonts, no PIL, no pygame; a pure function of
plain data, so frames are deterministic to the pixel and tests check exact colours), and,
like :mod:`cosplay_envs.avalon.render`, it draws only public state: the units, who owns each
supply centre, the phase. Press and orders are never drawn.

The map is schematic. Each of the 76 provinces (75 playable plus impassable Switzerland) has
a hand-placed point, :data:`PROVINCES`, on a layout that follows the printed board, and every
map pixel belongs to the nearest point or :data:`SHAPE_POINTS` point (a Voronoi diagram,
:func:`province_regions`), placed so that regions touch exactly where provinces are adjacent.
Water is blue with blue names, land beige, Switzerland grey, coasts a darker line; a land
province with a supply centre takes a tint of its owner's colour. At each point, top to
bottom: the name, the unit (an army square or a fleet triangle in its power's colour, with
the coast written beside a fleet on a split coast: ``NC``, ``SC``, ``EC``) and the supply
centre's ring, filled with the owner's colour (:data:`NEUTRAL` when unowned). A dislodged
unit is drawn smaller, below right of its province's point, outlined in :data:`DISLODGED`.
The strip under the map gives the phase and each power's colour and number of centres.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import cache

import numpy as np

from cosplay_envs.render import _GLYPH_MASKS as _DIGIT_MASKS

__all__ = [
    "DISLODGED",
    "HEIGHT",
    "LEGEND",
    "NEUTRAL",
    "POWER_COLOURS",
    "PROVINCES",
    "SC_OFFSET",
    "SHAPE_POINTS",
    "TINT",
    "UNIT",
    "WIDTH",
    "diplomacy_frame",
    "province_at",
    "province_regions",
    "stamp_text",
]

RGB = tuple[int, int, int]

#: Frame size in pixels (both multiples of 16, as video encoders want).
WIDTH, HEIGHT = 768, 656
#: Height of the legend strip under the map; the map is ``HEIGHT - LEGEND`` pixels tall.
LEGEND = 48
_MAP_HEIGHT = HEIGHT - LEGEND

#: Each power's units and ring fill; its centres' provinces take :data:`TINT` of it.
POWER_COLOURS: dict[str, RGB] = {
    "AUSTRIA": (200, 30, 30),
    "ENGLAND": (230, 100, 190),
    "FRANCE": (40, 120, 220),
    "GERMANY": (75, 65, 55),
    "ITALY": (30, 150, 50),
    "RUSSIA": (130, 60, 180),
    "TURKEY": (240, 190, 20),
}
WATER: RGB = (160, 196, 226)
LAND: RGB = (232, 222, 196)
IMPASSABLE: RGB = (165, 165, 165)
BORDER: RGB = (120, 120, 130)
COAST: RGB = (50, 70, 110)
INK: RGB = (30, 30, 36)
WATER_INK: RGB = (35, 65, 115)
#: Inside an unowned supply centre's ring.
NEUTRAL: RGB = (250, 250, 250)
#: The outline of a dislodged unit.
DISLODGED: RGB = (255, 40, 40)
_LEGEND_BG: RGB = (40, 40, 48)
_LEGEND_INK: RGB = (240, 240, 240)
#: How much of the owner's colour the province of an owned supply centre takes.
TINT = 0.45

#: Side of a unit's shape in pixels (a dislodged one is 6 smaller); its outline adds 2 a side.
UNIT = 16
#: The supply-centre ring is centred this many pixels below the province point.
SC_OFFSET = 16
_SC_RADIUS = 6
_NAME_ABOVE = 22  # the name's top row, above the province point

#: Province -> (x, y) pixel point and kind: ``W`` water, ``L`` land, ``S`` impassable.
#: Hand-placed on the standard board's layout so that no two provinces' names, units and
#: supply-centre rings overlap.
PROVINCES: dict[str, tuple[int, int, str]] = {
    "NAO": (90, 110, "W"), "NWG": (330, 40, "W"), "BAR": (600, 25, "W"),
    "IRI": (115, 235, "W"), "NTH": (305, 175, "W"), "ENG": (175, 298, "W"),
    "MAO": (55, 370, "W"), "HEL": (335, 222, "W"), "SKA": (390, 158, "W"),
    "BAL": (450, 215, "W"), "BOT": (480, 145, "W"), "WES": (190, 520, "W"),
    "LYO": (260, 488, "W"), "TYS": (320, 545, "W"), "ION": (470, 590, "W"),
    "ADR": (430, 470, "W"), "AEG": (570, 555, "W"), "EAS": (660, 580, "W"),
    "BLA": (650, 425, "W"),
    "CLY": (195, 120, "L"), "EDI": (238, 140, "L"), "LVP": (190, 182, "L"),
    "YOR": (238, 200, "L"), "WAL": (180, 240, "L"), "LON": (238, 252, "L"),
    "NWY": (375, 105, "L"), "SWE": (430, 115, "L"), "FIN": (520, 95, "L"),
    "STP": (610, 115, "L"), "DEN": (385, 200, "L"), "LVN": (530, 205, "L"),
    "MOS": (650, 215, "L"), "BRE": (190, 345, "L"), "PIC": (248, 318, "L"),
    "BEL": (292, 288, "L"), "HOL": (325, 265, "L"), "KIE": (370, 258, "L"),
    "BER": (418, 250, "L"), "PRU": (475, 250, "L"), "WAR": (520, 295, "L"),
    "RUH": (330, 312, "L"), "MUN": (365, 350, "L"), "SIL": (440, 300, "L"),
    "BOH": (425, 345, "L"), "GAL": (500, 345, "L"), "UKR": (580, 305, "L"),
    "SEV": (670, 330, "L"), "PAR": (235, 368, "L"), "BUR": (288, 352, "L"),
    "GAS": (205, 415, "L"), "MAR": (275, 440, "L"), "TYR": (385, 390, "L"),
    "VIE": (445, 385, "L"), "BUD": (505, 395, "L"), "RUM": (580, 410, "L"),
    "ARM": (735, 430, "L"), "POR": (40, 455, "L"), "SPA": (115, 460, "L"),
    "PIE": (318, 432, "L"), "VEN": (372, 428, "L"), "TRI": (455, 440, "L"),
    "SER": (500, 455, "L"), "BUL": (560, 470, "L"), "CON": (615, 490, "L"),
    "ANK": (690, 480, "L"), "SMY": (665, 530, "L"), "SYR": (740, 550, "L"),
    "TUS": (338, 478, "L"), "ROM": (365, 510, "L"), "APU": (420, 520, "L"),
    "NAP": (410, 560, "L"), "ALB": (475, 492, "L"), "GRE": (515, 535, "L"),
    "NAF": (120, 575, "L"), "TUN": (260, 580, "L"), "SWI": (325, 392, "S"),
}  # fmt: skip

#: Further points of a province: nothing is drawn at them; they stretch its region of the
#: map so that two regions share a border exactly where the provinces are adjacent.
SHAPE_POINTS: dict[str, tuple[tuple[int, int], ...]] = {
    "NAO": ((150, 30), (25, 230)), "NWG": ((250, 25), (470, 8), (530, 4)),
    "NWY": ((470, 50), (545, 45)), "STP": ((555, 150),), "SWE": ((440, 170),),
    "BAL": ((405, 225),), "MUN": ((390, 305), (335, 352)), "BUR": ((255, 395),),
    "SPA": ((180, 470), (212, 482)), "MAR": ((232, 440),),
    "MAO": ((130, 400), (70, 545), (110, 515)), "WES": ((250, 530),), "LYO": ((305, 470),),
    "ION": ((320, 605), (390, 605), (560, 605), (470, 545)),
    "NAP": ((375, 560),), "ADR": ((440, 505),), "APU": ((400, 490),), "VEN": ((372, 462),),
    "TYR": ((350, 410),), "ALB": ((470, 460),), "MOS": ((585, 255),), "BLA": ((600, 450),),
    "SMY": ((715, 500),), "SYR": ((770, 480),), "NTH": ((280, 245),),
    "ENG": ((238, 285), (262, 282)),
}  # fmt: skip

# 3x5 letter glyphs (rows top to bottom), beside render's digits, for names and the phase.
_LETTERS = {
    "A": "010101111101101", "B": "110101110101110", "C": "011100100100011",
    "D": "110101101101110", "E": "111100110100111", "F": "111100110100100",
    "G": "011100101101011", "H": "101101111101101", "I": "111010010010111",
    "J": "001001001101010", "K": "101101110101101", "L": "100100100100111",
    "M": "101111101101101", "N": "110101101101101", "O": "010101101101010",
    "P": "110101110100100", "Q": "010101101110011", "R": "110101110101101",
    "S": "011100010001110", "T": "111010010010010", "U": "101101101101111",
    "V": "101101101101010", "W": "101101101111101", "X": "101101010101101",
    "Y": "101101010010010", "Z": "111001010100111", "/": "001001010100100",
}  # fmt: skip
_MASKS = {
    **_DIGIT_MASKS,
    **{c: np.array([b == "1" for b in bits]).reshape(5, 3) for c, bits in _LETTERS.items()},
}


def province_at(location: str) -> tuple[int, int]:
    """The ``(x, y)`` pixel point of an engine location (``"STP/SC"`` is ``STP``'s point).

    Raises ``ValueError`` for a location the standard map does not have.
    """
    x, y, _ = PROVINCES[_province(location)]
    return x, y


@cache
def province_regions() -> np.ndarray:
    """Which province each map pixel belongs to: ``(HEIGHT - LEGEND, WIDTH)`` indices.

    Index ``i`` is the ``i``-th key of :data:`PROVINCES`. A pixel goes to the nearest of the
    province points and :data:`SHAPE_POINTS` (ties to the first point listed, so every run
    draws the same map). Built once per process, in a fraction of a second; read-only.
    """
    names = list(PROVINCES)
    seeds = [(i, x, y) for i, (x, y, _) in enumerate(PROVINCES.values())]
    seeds += [(names.index(p), x, y) for p, points in SHAPE_POINTS.items() for x, y in points]
    rows = np.arange(_MAP_HEIGHT, dtype=np.int32)[:, None]
    cols = np.arange(WIDTH, dtype=np.int32)[None, :]
    best = np.full((_MAP_HEIGHT, WIDTH), np.iinfo(np.int32).max, dtype=np.int32)
    labels = np.zeros((_MAP_HEIGHT, WIDTH), dtype=np.int16)
    for index, px, py in seeds:
        dist = (rows - py) ** 2 + (cols - px) ** 2
        closer = dist < best
        np.copyto(best, dist, where=closer)
        labels[closer] = index
    labels.flags.writeable = False
    return labels


def stamp_text(frame: np.ndarray, x: int, y: int, text: str, colour: RGB, scale: int = 2) -> int:
    """Write ``text`` (digits, letters, ``/``) with its top-left corner at ``(x, y)``.

    Returns the x just past the text. A character the font lacks (a space) leaves a gap;
    pixels off the frame are clipped.
    """
    height, width = frame.shape[:2]
    for char in text.upper():
        if char in _MASKS:
            ys, xs = _glyph_pixels(char, scale)
            ys, xs = ys + y, xs + x
            keep = (ys >= 0) & (ys < height) & (xs >= 0) & (xs < width)
            frame[ys[keep], xs[keep]] = colour
        x += 4 * scale
    return x


def diplomacy_frame(
    phase: str,
    units: Mapping[str, Sequence[str]],
    centres: Mapping[str, Sequence[str]],
    retreats: Mapping[str, Sequence[str]] | None = None,
    supply_centres: Sequence[str] = (),
) -> np.ndarray:
    """The board as a ``(HEIGHT, WIDTH, 3)`` ``uint8`` frame (a new array each call).

    Args:
        phase: the engine's short phase name (``"S1901M"``, ``"COMPLETED"``), stamped below.
        units: power -> units in the engine's spelling (``"A PAR"``, ``"F STP/SC"``).
        centres: power -> owned supply centres (``"PAR"``).
        retreats: power -> dislodged units (a retreat phase's), in the same spelling.
        supply_centres: the map's supply centres; those nobody owns get a :data:`NEUTRAL`
            ring (an owned one gets its owner's ring in any case).

    Raises:
        ValueError: a power, unit or province the standard map does not have, named.
    """
    image, pixels, overlay, overlay_colours = _static_layer()
    frame = np.empty((HEIGHT, WIDTH, 3), dtype=np.uint8)
    frame[:_MAP_HEIGHT] = image
    frame[_MAP_HEIGHT:] = _LEGEND_BG
    flat = frame[:_MAP_HEIGHT].reshape(-1, 3)  # a view: the map rows are contiguous
    index = {name: i for i, name in enumerate(PROVINCES)}
    owner: dict[str, str] = {}
    for power, held in sorted(centres.items()):
        tint = _tints()[_power(power)]
        for centre in held:
            province = _province(centre)
            owner[province] = power.upper()
            flat[pixels[index[province]]] = tint
    flat[overlay] = overlay_colours
    for province in sorted({*(_province(c) for c in supply_centres), *owner}):
        x, y = province_at(province)
        power = owner.get(province)
        _ring(frame, x, y + SC_OFFSET, NEUTRAL if power is None else POWER_COLOURS[power])
    for table, dislodged in ((units, False), (retreats or {}, True)):
        for power, placed in sorted(table.items()):
            colour = POWER_COLOURS[_power(power)]
            for unit in placed:
                _unit(frame, unit, colour, dislodged)
    _legend(frame, phase, centres)
    return frame


# ---------------------------------------------------------------------- drawing helpers
@cache
def _glyph_pixels(char: str, scale: int) -> tuple[np.ndarray, np.ndarray]:
    """Row and column offsets of ``char``'s lit pixels at ``scale`` (cached: few glyphs)."""
    big = np.kron(_MASKS[char], np.ones((scale, scale), dtype=bool))
    ys, xs = np.nonzero(big)
    ys.flags.writeable = xs.flags.writeable = False  # shared by every call
    return ys, xs


def _text_width(text: str, scale: int = 2) -> int:
    return len(text) * 4 * scale - scale


@cache
def _static_layer() -> tuple[np.ndarray, tuple[np.ndarray, ...], np.ndarray, np.ndarray]:
    """What every frame shares: fills, each province's pixels, and the lines and names.

    Returns the fill image, each province's flat pixel indices (for the owner tint), and
    the overlay drawn over the tint: flat indices and their colours (borders, coasts,
    names). Built once per process; the arrays are read-only.
    """
    labels = province_regions()
    kinds = [kind for _, _, kind in PROVINCES.values()]
    fills = {"W": WATER, "L": LAND, "S": IMPASSABLE}
    image = np.asarray([fills[k] for k in kinds], dtype=np.uint8)[labels]
    water = np.asarray([k == "W" for k in kinds])[labels]
    lines = np.zeros((_MAP_HEIGHT, WIDTH, 3), dtype=np.uint8)
    drawn = np.zeros((_MAP_HEIGHT, WIDTH), dtype=bool)
    # A pixel whose left or upper neighbour is in another region is on a border.
    edge = np.zeros_like(drawn)
    shore = np.zeros_like(drawn)
    edge[:, 1:] = labels[:, 1:] != labels[:, :-1]
    shore[:, 1:] = water[:, 1:] != water[:, :-1]
    edge[1:, :] |= labels[1:, :] != labels[:-1, :]
    shore[1:, :] |= water[1:, :] != water[:-1, :]
    lines[edge], lines[shore] = BORDER, COAST
    drawn |= edge | shore
    for province, (x, y, kind) in PROVINCES.items():
        colour = WATER_INK if kind == "W" else INK
        stamp_text(lines, x - _text_width(province) // 2, y - _NAME_ABOVE, province, colour)
        ys, xs = _name_pixels(province, x, y)
        drawn[ys, xs] = True
    flat_labels = labels.ravel()
    order = np.argsort(flat_labels, kind="stable")
    cuts = np.searchsorted(flat_labels[order], np.arange(1, len(kinds)))
    pixels = tuple(np.split(order, cuts))
    overlay = np.flatnonzero(drawn)
    overlay_colours = lines.reshape(-1, 3)[overlay]
    for array in (image, overlay, overlay_colours, *pixels):
        array.flags.writeable = False
    return image, pixels, overlay, overlay_colours


def _name_pixels(province: str, x: int, y: int) -> tuple[np.ndarray, np.ndarray]:
    """The pixels of ``province``'s name as drawn at its point (for the overlay mask)."""
    left, top = x - _text_width(province) // 2, y - _NAME_ABOVE
    parts = [_glyph_pixels(c, 2) for c in province]
    ys = np.concatenate([py + top for py, _ in parts])
    xs = np.concatenate([px + left + 8 * i for i, (_, px) in enumerate(parts)])
    return ys, xs


@cache
def _tints() -> dict[str, np.ndarray]:
    """Each power's province tint: :data:`TINT` of its colour over :data:`LAND`."""
    land = np.asarray(LAND, dtype=np.float64)
    return {
        p: np.round(land * (1 - TINT) + np.asarray(c) * TINT).astype(np.uint8)
        for p, c in POWER_COLOURS.items()
    }


def _shape(kind: str, size: int) -> np.ndarray:
    """A ``size`` x ``size`` mask: a square (army) or an upward triangle, a sail (fleet)."""
    if kind == "A":
        return np.ones((size, size), dtype=bool)
    rows, cols = np.mgrid[0:size, 0:size]
    centre = (size - 1) / 2
    return np.abs(cols - centre) <= rows * centre / (size - 1) + 0.5


def _paint(frame: np.ndarray, x: int, y: int, mask: np.ndarray, colour: RGB) -> None:
    """Paint ``mask``'s true pixels in ``colour``, centred on ``(x, y)``."""
    size = mask.shape[0]
    top, left = y - size // 2, x - size // 2
    frame[top : top + size, left : left + size][mask] = colour


def _ring(frame: np.ndarray, x: int, y: int, fill: RGB) -> None:
    """A supply centre: a dark ring around a disc of ``fill``."""
    r = _SC_RADIUS
    ys, xs = np.mgrid[-r - 1 : r + 2, -r - 1 : r + 2]
    d2 = ys**2 + xs**2
    patch = frame[y - r - 1 : y + r + 2, x - r - 1 : x + r + 2]
    patch[d2 <= (r + 1) ** 2] = INK
    patch[d2 <= (r - 1) ** 2] = fill


def _unit(frame: np.ndarray, unit: str, colour: RGB, dislodged: bool) -> None:
    """Draw ``"A PAR"`` / ``"F STP/SC"`` at its province (a dislodged one below right)."""
    kind, location = unit[:1], unit[2:]
    if kind not in ("A", "F") or unit[1:2] != " ":
        raise ValueError(f"unit {unit!r} is not 'A <province>' or 'F <province>'")
    x, y = province_at(location)
    size, edge = (UNIT - 6, DISLODGED) if dislodged else (UNIT, INK)
    if dislodged:
        x, y = x + UNIT + 2, y + UNIT - 2
    _paint(frame, x, y, _shape(kind, size + 4), edge)
    _paint(frame, x, y, _shape(kind, size), colour)
    if "/" in location and not dislodged:  # which coast: "SC" beside the fleet
        stamp_text(frame, x + UNIT // 2 + 4, y - 5, location[-2:], INK)


def _legend(frame: np.ndarray, phase: str, centres: Mapping[str, Sequence[str]]) -> None:
    """The strip under the map: the phase, then each power's swatch, name and centres."""
    top = _MAP_HEIGHT + (LEGEND - 10) // 2
    x = stamp_text(frame, 12, top, phase, _LEGEND_INK) + 24
    counts = {p.upper(): len(cs) for p, cs in centres.items()}
    for power, colour in POWER_COLOURS.items():
        frame[top - 1 : top + 11, x : x + 12] = colour
        x = stamp_text(frame, x + 18, top, f"{power[:3]} {counts.get(power, 0)}", _LEGEND_INK)
        x += 18


def _power(power: str) -> str:
    name = power.upper()
    if name not in POWER_COLOURS:
        raise ValueError(f"unknown power {power!r}; the powers are {', '.join(POWER_COLOURS)}")
    return name


def _province(location: str) -> str:
    province = location.upper()[:3]
    if province not in PROVINCES or len(location) not in (3, 6):
        raise ValueError(f"unknown location {location!r}: not a province of the standard map")
    return province
