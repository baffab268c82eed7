import json

from mcap.reader import make_reader

from cosplay_agents.core.trajectory import (
    METADATA_NAME,
    Step,
    Trajectory,
    iter_trajectories,
    read_mcap,
    write_mcap,
)


def _trajectory(episode_id="ep-1"):
    steps = [
        Step(0, "player_0", "You see:\n 2 . .\n", "say hi", "say hi", 0.0,
             {"role": "merlin", "quest": 1, "game_over": False}, extras={"intention": "probe"}),
        Step(1, "player_1", "text two", 3, "left", 0.25, {}, False, False, {"skill": "s-1"}),
        Step(2, "player_0", "", "vote approve", "vote approve", 1.0, {"won": True}, True, False,
             {"prompt": [{"role": "user", "content": "x"}], "adapter": None, "n": 2.5}),
    ]  # fmt: skip
    return Trajectory(
        episode_id, "avalon", 7, {"player_0": "random", "player_1": "scripted"}, steps,
        {"suite": "t", "return": 1.0, "outcome": {"won": True}},
    )  # fmt: skip


def test_round_trip_every_field(tmp_path):
    trajectory = _trajectory()
    path = write_mcap(tmp_path / "ep.mcap", trajectory)
    back = read_mcap(path)
    assert back == trajectory
    assert isinstance(back.steps[1].action, int) and isinstance(back.steps[0].action, str)
    assert back.steps[0].predicates["quest"] == 1 and back.steps[0].predicates["game_over"] is False
    assert [p.name for p in tmp_path.iterdir()] == ["ep.mcap"]  # no temporary file left


def test_readable_by_mcap_reader(tmp_path):
    path = write_mcap(tmp_path / "ep.mcap", _trajectory())
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        messages = list(reader.iter_messages(log_time_order=True))
        summary = reader.get_summary()
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    topics = sorted(c.topic for c in summary.channels.values())
    assert topics == ["/agent/player_0", "/agent/player_1"]
    assert {c.message_encoding for c in summary.channels.values()} == {"json"}
    assert [m.log_time for _, _, m in messages] == [0, 1, 2]
    assert [c.topic for _, c, _ in messages] == [
        "/agent/player_0",
        "/agent/player_1",
        "/agent/player_0",
    ]
    assert json.loads(messages[1][2].data)["action_name"] == "left"
    assert json.loads(metadata[METADATA_NAME]["seed"]) == 7
    assert all(s.name == "cosplay.Step" and s.encoding == "jsonschema" for s, _, _ in messages)


def test_files_are_reproducible(tmp_path):
    a = write_mcap(tmp_path / "a.mcap", _trajectory()).read_bytes()
    b = write_mcap(tmp_path / "b.mcap", _trajectory()).read_bytes()
    assert a == b  # no clocks anywhere in the file


def test_iter_trajectories_sorted_and_recursive(tmp_path):
    write_mcap(tmp_path / "x" / "b.mcap", _trajectory("b"))
    write_mcap(tmp_path / "a.mcap", _trajectory("a"))
    (tmp_path / ".c.mcap.123.tmp").write_bytes(b"partial")
    assert [t.episode_id for t in iter_trajectories(tmp_path)] == ["a", "b"]


def test_seat_without_steps_still_gets_a_channel(tmp_path):
    t = Trajectory("e", "2048", 0, {"player": "random"}, [], {})
    assert read_mcap(write_mcap(tmp_path / "e.mcap", t)) == t
