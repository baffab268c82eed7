"""The explorer's parts on their own: PNG frames, verified replays, step payloads, banks."""

from __future__ import annotations

import struct
import zlib

import gymnasium as gym
import numpy as np

import cosplay_envs  # noqa: F401  (registers the ids)
from cosplay_agents.core.records import CallRecord, DecisionRecord
from cosplay_agents.core.trajectory import Step, Trajectory
from cosplay_agents.explorer.banks import resolve_instance
from cosplay_agents.explorer.episodes import episode_payload, episode_summary, plan_step
from cosplay_agents.explorer.frames import png_bytes, replay_frames


def _decode_png(data: bytes) -> np.ndarray:
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, chunks = 8, {}
    while pos < len(data):
        (size,) = struct.unpack(">I", data[pos : pos + 4])
        tag = data[pos + 4 : pos + 8]
        body = data[pos + 8 : pos + 8 + size]
        assert struct.unpack(">I", data[pos + 8 + size : pos + 12 + size])[0] == zlib.crc32(
            tag + body
        )
        chunks[tag] = body
        pos += 12 + size
    width, height, depth, color, *_ = struct.unpack(">IIBBBBB", chunks[b"IHDR"])
    assert (depth, color) == (8, 2)
    rows = np.frombuffer(zlib.decompress(chunks[b"IDAT"]), np.uint8).reshape(height, -1)
    assert (rows[:, 0] == 0).all()
    return rows[:, 1:].reshape(height, width, 3)


def test_png_bytes_round_trip():
    image = np.arange(5 * 7 * 3, dtype=np.uint8).reshape(5, 7, 3)
    assert (_decode_png(png_bytes(image)) == image).all()


def _board(env) -> np.ndarray:
    """A stand-in ``rgb_array``: the 2048 board's tiles as grey levels."""
    text = env.unwrapped.render() if env.render_mode == "ansi" else ""
    level = sum(map(ord, text)) % 256
    return np.full((4, 4, 3), level, dtype=np.uint8)


def _trajectory(seed: int = 3, n: int = 6) -> Trajectory:
    env = gym.make("cosplay/2048-v0")
    obs, _ = env.reset(seed=seed)
    steps = []
    for t in range(n):
        action = [0, 1, 2, 3][t % 4]
        steps.append(Step(t, "player", obs["text"], action, str(action), 0.0, {}))
        obs, *_ = env.step(action)
    return Trajectory("e", "2048", seed, {"player": "x"}, steps)


def test_replay_keeps_a_frame_per_step_while_the_text_matches():
    make = lambda game, kwargs: (gym.make("cosplay/2048-v0", render_mode="ansi"), _board)  # noqa: E731
    trajectory = _trajectory()
    frames, note = replay_frames(trajectory, make=make)
    assert sorted(frames) == list(range(6)) and note == ""
    assert all(_decode_png(png).shape == (4, 4, 3) for png in frames.values())
    changed = list(trajectory.steps)
    changed[4] = Step(4, "player", "another board", 0, "0", 0.0, {})
    frames, note = replay_frames(Trajectory("e", "2048", 3, {"player": "x"}, changed), make=make)
    assert sorted(frames) == [0, 1, 2, 3]
    assert note.startswith("frames stop at step 4: the replay no longer shows the recorded")


def test_board_games_draw_frames_and_social_games_give_none():
    frames, note = replay_frames(_trajectory())  # 2048 draws its board (rgb_array)
    assert sorted(frames) == list(range(6)) and note == ""
    assert _decode_png(frames[0]).shape == (4 * 32 + 5 * 2, 4 * 32 + 5 * 2, 3)
    avalon = Trajectory("e", "avalon", 0, {}, [Step(0, "player_0", "x", "pass", "pass", 0.0, {})])
    assert replay_frames(avalon) == ({}, "")


PROMPT = [
    {"role": "system", "content": "You play."},
    {"role": "user", "content": "Plan:\n   1. merge\n>> 2. keep the corner\n   3. wait"},
]


def test_plan_step_is_the_marked_line_of_the_prompt():
    assert plan_step(PROMPT) == "2. keep the corner"
    assert plan_step([{"role": "user", "content": "no plan"}]) == ""


def test_episode_payload_steps_seats_returns_and_fallbacks():
    call = CallRecord("action", PROMPT, "ACTION: 9", None, "m", None, 30, 3)
    record = DecisionRecord(
        "cosplay",
        "avalon",
        0,
        intention="[BUILD] a team",
        intention_source="fallback",
        skill="S0001",
        skill_name="team",
        skill_step=2,
        switch_reason="abort",
        switched=True,
        skill_parse="number",
        parse="fallback",
        fallback=True,
        calls=[call],
    )
    steps = [
        Step(0, "player_0", "obs 0", "pass", "pass", 0.0, {"score": 1}, extras=record.as_dict()),
        Step(1, "player_1", "obs 1", "approve", "approve", 1.0, {}, extras={"note": "own"}),
        Step(
            2,
            "player_0",
            "obs 2",
            "approve",
            "approve",
            0.5,
            {},
            extras={"decision_schema": 99, "agent": "a", "game": "avalon", "decision": 1},
        ),
    ]
    trajectory = Trajectory("ep", "avalon", 7, {"player_0": "cosplay", "player_1": "bot"}, steps)
    payload = episode_payload("r0-1", trajectory, None)
    assert payload["seats"] == ["player_0", "player_1"] and payload["title"] == "Avalon"
    assert [(s["seat"], s["i"], s["ret"]) for s in payload["steps"]] == [
        ("player_0", 0, 0.0),
        ("player_1", 0, 1.0),
        ("player_0", 1, 0.5),
    ]
    d = payload["steps"][0]["d"]
    assert d["fallbacks"] == ["action", "intention"]
    assert (d["plan_step"], d["switch_reason"], d["switched"]) == (
        "2. keep the corner",
        "abort",
        True,
    )
    assert d["calls"][0]["messages"] == PROMPT and d["calls"][0]["completion"] == "ACTION: 9"
    assert payload["steps"][0]["score"] == 1.0
    assert payload["steps"][1]["x"] == {"note": "own"} and payload["steps"][1]["d"] is None
    assert payload["steps"][2]["x_error"].startswith("decision record schema 99")
    assert episode_summary(payload) == {
        "decisions": 1,
        "fallbacks": 1,
        "marked": 1,
        "switches": 1,
        "calls": 1,
    }


def test_instances_resolve_to_site_episodes_with_or_without_a_seat():
    keys = {"run--avalon--s0": "r0-4", "a/b": "r0-5"}
    assert resolve_instance("run--avalon--s0/player_2", keys.get) == ("r0-4", "player_2")
    assert resolve_instance("run--avalon--s0", keys.get) == ("r0-4", None)
    assert resolve_instance("a/b", keys.get) == ("r0-5", None)
    assert resolve_instance("elsewhere/player_1", keys.get) == (None, None)
