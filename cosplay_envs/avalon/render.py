"""``rgb_array`` frames for the social games (Avalon), drawn with numpy alone.

Same approach as :mod:`cosplay_envs.render` (same cell grid, :data:`~cosplay_envs.render.CELL`
pixel cells, :func:`~cosplay_envs.render.cell_origin`), and it reads only public game state:
the leader, the proposed team, the played quests and the rejections in a row. Nothing
secret (roles, votes before they are revealed, Fail cards by player) is drawn.

Layout, one row of five cells each:

* row 0, the players: cell ``seat`` shows the seat number; the leader has a filled
  :data:`LEADER` square in the cell's top-left corner, members of the proposed (or current)
  team a :data:`TEAM` bar along the cell's bottom edge;
* row 1, the quest track: :data:`QUEST_PENDING`, :data:`QUEST_SUCCESS` or :data:`QUEST_FAIL`;
* row 2, the rejected proposals in a row on this quest: one :data:`PIP_ON` pip per rejection,
  :data:`PIP_OFF` for the rest (five rejections end the game).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cosplay_envs.render import CELL, GAP, cell_origin, stamp_number

__all__ = [
    "BACKGROUND",
    "LEADER",
    "MARKER",
    "PIP",
    "PIP_OFF",
    "PIP_ON",
    "PLAYER",
    "QUEST_FAIL",
    "QUEST_PENDING",
    "QUEST_SUCCESS",
    "TEAM",
    "avalon_frame",
]

RGB = tuple[int, int, int]

BACKGROUND: RGB = (30, 30, 40)
PLAYER: RGB = (90, 90, 110)
LEADER: RGB = (240, 200, 30)
TEAM: RGB = (38, 110, 220)
QUEST_PENDING: RGB = (120, 120, 120)
QUEST_SUCCESS: RGB = (60, 180, 75)
QUEST_FAIL: RGB = (220, 50, 47)
PIP_ON: RGB = (230, 120, 30)
PIP_OFF: RGB = (60, 60, 72)
_DIGITS: RGB = (249, 246, 242)

#: Side of the leader square and height of the team bar, in pixels.
MARKER = 8
#: Side of a rejection pip, centred in its cell.
PIP = 16


def avalon_frame(game: Any) -> np.ndarray:
    """The table of an :class:`~cosplay_envs.avalon.rules.AvalonGame` as ``(H, W, 3)`` ``uint8``."""
    n, quests, max_rej = game.N_PLAYERS, len(game.TEAM_SIZES), game.MAX_REJECTIONS
    cols = max(n, quests, max_rej)
    frame = np.empty((GAP + 3 * (CELL + GAP), GAP + cols * (CELL + GAP), 3), dtype=np.uint8)
    frame[:] = BACKGROUND
    team = set(game.proposal or ())
    for seat in range(n):
        y, x = cell_origin(0, seat)
        frame[y : y + CELL, x : x + CELL] = PLAYER
        stamp_number(frame, 0, seat, seat, _DIGITS)
        if seat == game.leader:
            frame[y : y + MARKER, x : x + MARKER] = LEADER
        if seat in team:
            frame[y + CELL - MARKER : y + CELL, x : x + CELL] = TEAM
    for index in range(quests):
        y, x = cell_origin(1, index)
        if index < len(game.quests):
            colour = QUEST_SUCCESS if game.quests[index].success else QUEST_FAIL
        else:
            colour = QUEST_PENDING
        frame[y : y + CELL, x : x + CELL] = colour
    off = (CELL - PIP) // 2
    for index in range(max_rej):
        y, x = cell_origin(2, index)
        colour = PIP_ON if index < game.rejections else PIP_OFF
        frame[y + off : y + off + PIP, x + off : x + off + PIP] = colour
    return frame
