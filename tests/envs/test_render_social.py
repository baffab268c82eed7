"""Avalon's ``rgb_array`` frames: exact pixels for known tables, frames that follow the game."""

from __future__ import annotations

import warnings

import numpy as np
from pettingzoo.test import render_test

from cosplay_envs import avalon_v0
from cosplay_envs.avalon import render as rs
from cosplay_envs.render import CELL, cell_origin

ROLES = ["Merlin", "Servant", "Servant", "Minion", "Assassin"]


def _env(**state):
    env = avalon_v0.env(rounds=0, render_mode="rgb_array")
    env.reset(options={"state": {"roles": ROLES, "leader": 0, **state}})
    return env


def _px(frame: np.ndarray, r: int, c: int, dy: int = 1, dx: int = 1) -> tuple[int, ...]:
    y, x = cell_origin(r, c)
    return tuple(int(v) for v in frame[y + dy, x + dx])


def _play_quest(env, team: str, cards: dict[int, str]) -> None:
    env.step(f"propose {team}")
    while env.unwrapped._game.phase == "vote":
        env.step("approve")
    while env.unwrapped._game.phase == "quest":
        seat = int(env.agent_selection.rsplit("_", 1)[1])
        env.step(cards.get(seat, "success"))


def test_shape_dtype_and_declared() -> None:
    env = _env()
    assert "rgb_array" in env.metadata["render_modes"]
    frame = env.render()
    assert frame.shape == (104, 172, 3) and frame.dtype == np.uint8


def test_leader_marker_pending_quests_and_no_pips() -> None:
    frame = _env(leader=2).render()
    assert _px(frame, 0, 2) == rs.LEADER
    for seat in (0, 1, 3, 4):
        assert _px(frame, 0, seat) == rs.PLAYER
    for quest in range(5):
        assert _px(frame, 1, quest) == rs.QUEST_PENDING
        assert _px(frame, 2, quest, CELL // 2, CELL // 2) == rs.PIP_OFF


def test_scenario_quests_and_rejections() -> None:
    frame = _env(fails=[0, 1], rejections=3).render()
    assert _px(frame, 1, 0) == rs.QUEST_SUCCESS
    assert _px(frame, 1, 1) == rs.QUEST_FAIL
    assert _px(frame, 1, 2) == rs.QUEST_PENDING
    pips = [_px(frame, 2, i, CELL // 2, CELL // 2) for i in range(5)]
    assert pips == [rs.PIP_ON] * 3 + [rs.PIP_OFF] * 2


def test_team_bar_and_frame_changes_when_a_quest_resolves() -> None:
    env = _env()
    env.step("propose 0,3")
    frame = env.render()
    bottom = CELL - 1
    assert _px(frame, 0, 0, bottom) == rs.TEAM and _px(frame, 0, 3, bottom) == rs.TEAM
    assert _px(frame, 0, 1, bottom) == rs.PLAYER
    while env.unwrapped._game.phase == "vote":
        env.step("approve")
    before = env.render()
    while env.unwrapped._game.phase == "quest":
        seat = int(env.agent_selection.rsplit("_", 1)[1])
        env.step("fail" if ROLES[seat] == "Minion" else "success")
    after = env.render()
    assert _px(before, 1, 0) == rs.QUEST_PENDING
    assert _px(after, 1, 0) == rs.QUEST_FAIL
    assert not np.array_equal(before, after)
    assert _px(after, 0, 1) == rs.LEADER  # the leader passed clockwise
    # a second quest, all success: green
    _play_quest(env, "1,2,4", {})
    assert _px(env.render(), 1, 1) == rs.QUEST_SUCCESS


def test_render_test_passes_with_rgb_array() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        render_test(lambda render_mode=None: avalon_v0.env(render_mode=render_mode))
    par = avalon_v0.parallel_env(render_mode="rgb_array")
    par.reset(seed=0)
    assert par.render().shape == (104, 172, 3)
