import asyncio
import json
import subprocess
import sys
import warnings

import numpy as np
import pytest

from cosplay_agents.core.policy import legal_action_ids
from cosplay_agents.core.trajectory import read_mcap
from cosplay_agents.harness.agents import register_agent
from cosplay_agents.harness.run.records import iter_records, record_path
from cosplay_agents.harness.run.runner import arun_suite, run_suite
from cosplay_agents.harness.suite.load import load_suite, parse_suite


class SlowPolicy:
    """Random legal moves after an async wait: lets a test interrupt episodes mid-flight."""

    def __init__(self, seed=None, latency=0.002, fail_on_seed=None):
        self.latency, self.fail_on_seed = latency, fail_on_seed
        self.rng = np.random.default_rng(seed)
        self.last_extras = {}

    def reset(self, seed=None):
        self.rng = np.random.default_rng(seed)

    def act(self, observation, info):
        return int(self.rng.choice(legal_action_ids(observation)))

    async def aact(self, observation, info):
        await asyncio.sleep(self.latency)
        action = self.act(observation, info)
        self.last_extras = {"intention": f"move {action}"}
        return action


class RaisingPolicy(SlowPolicy):
    def act(self, observation, info):
        raise RuntimeError("policy exploded")


register_agent("slow", lambda game, seed=None, **kw: SlowPolicy(seed, **kw), replace=True)
register_agent("raising", lambda game, seed=None, **kw: RaisingPolicy(seed), replace=True)


def _suite(n=6, agents=("slow",), concurrency=4):
    return parse_suite(
        {
            "name": "r",
            "agents": list(agents),
            "concurrency": concurrency,
            "games": {"2048": {"episodes": n, "max_steps": 8}},
        }
    )


def _strip(record):
    return {k: v for k, v in record.items() if k != "wall_seconds"}


def test_smoke_suite_end_to_end(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        summary = run_suite(load_suite("smoke"), tmp_path)
    records = list(iter_records(tmp_path))
    expected = load_suite("smoke").count() - sum(
        1 for s in load_suite("smoke").episodes() if s.game in summary.skipped_games
    )
    assert summary.ran == len(records) == expected
    for record in records:
        if record["status"] != "ok":
            continue
        assert sum(record["rewards"]) == pytest.approx(record["return"])
        assert record["length"] == len(record["rewards"])
        trajectory = read_mcap(tmp_path / record["trajectory"])
        mine = [s for s in trajectory.steps if s.agent == record["seat"]]
        assert [s.reward for s in mine] == pytest.approx(record["rewards"])
        assert all(isinstance(s.text, str) and s.text for s in mine)
    assert json.loads((tmp_path / "skipped.json").read_text()) == summary.skipped_games


def test_resume_after_interrupt_loses_and_duplicates_nothing(tmp_path):
    suite = _suite(n=12)
    with pytest.raises(TimeoutError):
        asyncio.run(asyncio.wait_for(arun_suite(suite, tmp_path / "a"), timeout=0.05))
    partial = {r["episode_id"] for r in iter_records(tmp_path / "a")}
    assert len(partial) < 12
    assert not list((tmp_path / "a").rglob("*.tmp"))  # interrupted writes leave no debris
    summary = run_suite(suite, tmp_path / "a")
    assert summary.resumed == len(partial) and summary.ran == 12 - len(partial)
    clean = run_suite(suite, tmp_path / "b")
    assert clean.ran == 12
    a = [_strip(r) for r in iter_records(tmp_path / "a")]
    b = [_strip(r) for r in iter_records(tmp_path / "b")]
    assert a == b and len(a) == 12
    again = run_suite(suite, tmp_path / "a")
    assert (again.ran, again.resumed) == (0, 12)


def test_changed_suite_reruns_stale_records(tmp_path):
    run_suite(_suite(n=2), tmp_path)
    changed = _suite(n=2).override(max_steps=3)
    summary = run_suite(changed, tmp_path)
    assert summary.ran == 2 and summary.stale == 2
    assert all(r["length"] <= 3 for r in iter_records(tmp_path))


def test_raising_policy_is_recorded_and_run_goes_on(tmp_path):
    summary = run_suite(_suite(n=2, agents=("raising", "slow")), tmp_path)
    assert (summary.ran, summary.failed) == (4, 2)
    by_status = {}
    for record in iter_records(tmp_path):
        by_status.setdefault(record["status"], []).append(record)
    assert {r["agent"] for r in by_status["failed"]} == {"raising"}
    assert by_status["failed"][0]["error"] == "RuntimeError: policy exploded"
    assert "policy exploded" in by_status["failed"][0]["traceback"]
    assert len(by_status["ok"]) == 2
    # failed records count as done unless asked to retry
    assert run_suite(_suite(n=2, agents=("raising", "slow")), tmp_path).ran == 0
    assert run_suite(_suite(n=2, agents=("raising",)), tmp_path, retry_failed=True).ran == 2


def test_agent_extras_reach_the_trajectory(tmp_path):
    run_suite(_suite(n=1), tmp_path)
    (record,) = iter_records(tmp_path)
    steps = read_mcap(tmp_path / record["trajectory"]).steps
    assert steps and all(s.extras["intention"] == f"move {s.action}" for s in steps)
    assert all(s.action_name in ("up", "right", "down", "left") for s in steps)


CHILD = """
import sys
from cosplay_agents.harness.run.runner import run_suite
from cosplay_agents.harness.suite.load import parse_suite
suite = parse_suite({"name": "d", "agents": ["random", "scripted"], "games": {
    "2048": {"episodes": 2, "max_steps": 10}, "candy": {"episodes": 1, "max_steps": 5},
    "avalon": {"episodes": 1, "seats": ["player_2"], "opponents": "random"}}})
run_suite(suite, sys.argv[1])
"""


def test_deterministic_across_processes(tmp_path):
    for name in ("p1", "p2"):
        subprocess.run([sys.executable, "-c", CHILD, str(tmp_path / name)], check=True)
    a = [_strip(r) for r in iter_records(tmp_path / "p1")]
    b = [_strip(r) for r in iter_records(tmp_path / "p2")]
    assert a == b and len(a) >= 4
    for record in a:
        rel = record_path("", record["episode_id"]).name.replace(".json", ".mcap")
        first = (tmp_path / "p1" / "trajectories" / rel).read_bytes()
        assert first == (tmp_path / "p2" / "trajectories" / rel).read_bytes()


def test_cancelled_run_writes_every_episode_it_played(tmp_path, monkeypatch):
    """Ctrl-C while played episodes wait for the writer: each one still gets its record.

    A slow writer (50 ms a record) lets the four slots fill its queue and then wait to enter
    it; the second record cancels the run, so all the others are written on the way out.
    """
    from cosplay_agents.harness.run import runner

    played = []
    real_play = runner.play

    async def counting_play(spec, trajectories=True):
        episode = await real_play(spec, trajectories)
        played.append(spec.episode_id)
        return episode

    monkeypatch.setattr(runner, "play", counting_play)
    monkeypatch.setattr(runner, "WRITER_PAUSE_S", 0.05)
    suite = _suite(n=40, agents=("random",), concurrency=4)

    async def main():
        task = asyncio.current_task()
        await asyncio.sleep(0.2)  # (the run below starts on a loop that has settled)
        executor = runner.LocalExecutor()
        records = []

        def finished(record):
            records.append(record)
            if len(records) == 2:
                task.cancel()

        await executor.arun(iter(suite.episodes()), 40, tmp_path, suite, finished)

    with pytest.raises(asyncio.CancelledError):
        asyncio.run(main())
    written = sorted(r["episode_id"] for r in iter_records(tmp_path))
    assert len(played) > 2 + 4  # two written, a full queue, and slots waiting to enter it
    assert written == sorted(played)


def test_writer_failure_stops_the_run_with_its_error(tmp_path, monkeypatch):
    from cosplay_agents.harness.run import runner

    def full_disk(run_dir, output):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(runner, "write_episode", full_disk)
    with pytest.raises(OSError, match="No space left"):
        run_suite(_suite(n=12, agents=("random",), concurrency=3), tmp_path)
