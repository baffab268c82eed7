"""The Ray executor makes the local executor's records: same episodes, resume and failures.

One local Ray (2 CPUs) serves the whole module; it takes seconds to start, so the cluster
tests are marked slow and share it, and the smoke-suite runs both executors compare are made
once per module.
"""

import os
import shutil
import sys

import numpy as np
import pytest

from cosplay_agents.cli import main
from cosplay_agents.core.policy import legal_action_ids
from cosplay_agents.core.seeding import derive_seed
from cosplay_agents.harness.agents import register_agent
from cosplay_agents.harness.run.episode_run import TIMING_FIELDS, without_timings
from cosplay_agents.harness.run.ray_executor import RAY_MISSING, RayExecutor, RayExecutorError
from cosplay_agents.harness.run.records import iter_records, record_path, trajectory_path
from cosplay_agents.harness.run.runner import resolve_executor, run_suite
from cosplay_agents.harness.suite.load import load_suite, parse_suite


class FlakyPolicy:
    """Random legal moves; fails at its third decision of the episode it was told to fail."""

    def __init__(self, seed, fail_policy_seed, crash):
        self.fail_policy_seed, self.crash = fail_policy_seed, crash
        self.reset(seed)

    def reset(self, seed=None):
        self.seed, self.moves = seed, 0
        self.rng = np.random.default_rng(seed)

    def act(self, observation, info):
        self.moves += 1
        if self.seed == self.fail_policy_seed and self.moves == 3:
            if self.crash:  # the worker process dies, as if killed or out of memory
                os._exit(3)
            raise RuntimeError(f"policy exploded at move {self.moves}")
        return int(self.rng.choice(legal_action_ids(observation)))


def _flaky(game, seed=None, fail_seed=1, crash=False):
    """Fails in the episode of env seed ``fail_seed`` (a seat's policy seed derives from it)."""
    return FlakyPolicy(seed, derive_seed(fail_seed, "player"), crash)


register_agent("flaky", _flaky, replace=True)


def _flaky_suite(crash=False, concurrency=4):
    return parse_suite(
        {
            "name": "flaky",
            "agents": [{"name": "flaky", "options": {"crash": crash}}],
            "concurrency": concurrency,
            "games": {"2048": {"episodes": 4, "max_steps": 6}},
        }
    )


def _records(run_dir):
    return {r["episode_id"]: r for r in iter_records(run_dir)}


def _mcaps(run_dir):
    return {p.name: p.read_bytes() for p in (run_dir / "trajectories").glob("*.mcap")}


@pytest.fixture(scope="module")
def ray_cluster():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


@pytest.fixture(scope="module")
def smoke_runs(ray_cluster, tmp_path_factory):
    """The smoke suite (one seed per game) run by each executor into its own folder."""
    suite = load_suite("smoke").override(episodes=1)
    local, remote = tmp_path_factory.mktemp("local"), tmp_path_factory.mktemp("ray")
    summaries = (run_suite(suite, local), run_suite(suite, remote, executor=RayExecutor()))
    return suite, local, remote, summaries


@pytest.mark.slow
def test_ray_records_equal_local_records_bit_for_bit_but_timings(smoke_runs):
    suite, local, remote, (by_local, by_ray) = smoke_runs
    assert (by_ray.ran, by_ray.failed, by_ray.resumed) == (by_local.ran, 0, 0)
    assert by_ray.skipped_games == by_local.skipped_games
    mine, theirs = _records(local), _records(remote)
    assert len(mine) == by_local.ran > 20
    assert {r["game"] for r in mine.values()} >= {"2048", "tetris", "candy", "avalon"}
    assert {r["agent_name"] for r in mine.values()} == {"random", "scripted", "cosplay"}
    assert mine.keys() == theirs.keys()
    for episode_id, record in mine.items():
        assert without_timings(theirs[episode_id]) == without_timings(record), episode_id
    # only clock readings were left out: every record has its wall time, LLM rows latencies
    assert all("wall_seconds" in r for r in theirs.values())
    llm = [r for r in theirs.values() if r["agent_name"] == "cosplay"]
    assert llm and all(r["usage"][r["seat"]]["latency_s"] > 0 for r in llm)
    assert TIMING_FIELDS == {"wall_seconds", "latency_s"}
    assert _mcaps(remote) == _mcaps(local)  # the trajectories, byte for byte


@pytest.mark.slow
def test_ray_resumes_a_partial_run_and_repairs_a_bad_trajectory(smoke_runs, tmp_path):
    suite, local, _, _ = smoke_runs
    shutil.copytree(local, tmp_path, dirs_exist_ok=True)
    ids = sorted(_records(local))
    lost, damaged = ids[:2], ids[5]
    for episode_id in lost:  # killed in flight: neither file was written
        record_path(tmp_path, episode_id).unlink()
        trajectory_path(tmp_path, episode_id).unlink(missing_ok=True)
    trajectory_path(tmp_path, damaged).write_bytes(b"not an mcap")
    notes = []
    summary = run_suite(suite, tmp_path, executor=RayExecutor(workers=2), notify=notes.append)
    assert (summary.ran, summary.resumed, summary.failed) == (3, len(ids) - 3, 0)
    assert any(damaged in note and "rerunning" in note for note in notes)
    after = _records(tmp_path)
    for episode_id in [*lost, damaged]:
        assert without_timings(after[episode_id]) == without_timings(_records(local)[episode_id])
    assert _mcaps(tmp_path) == _mcaps(local)
    again = run_suite(suite, tmp_path, executor=RayExecutor(workers=2))
    assert (again.ran, again.resumed) == (0, len(ids))


@pytest.mark.slow
def test_a_failing_episode_is_recorded_as_the_local_executor_records_it(ray_cluster, tmp_path):
    by_local = run_suite(_flaky_suite(), tmp_path / "local")
    executor = RayExecutor(workers=2)
    by_ray = run_suite(_flaky_suite(), tmp_path / "ray", executor=executor)
    assert executor.last_layout == {"workers": 2, "serial": False}  # two episodes a worker
    assert (by_local.ran, by_local.failed) == (by_ray.ran, by_ray.failed) == (4, 1)
    mine, theirs = _records(tmp_path / "local"), _records(tmp_path / "ray")
    failed = theirs["flaky--flaky--2048--player--s1"]
    assert failed["status"] == "failed"
    assert failed["error"] == "RuntimeError: policy exploded at move 3"
    assert "trajectory" not in failed and "return" not in failed
    assert {k: without_timings(v) for k, v in theirs.items()} == {
        k: without_timings(v) for k, v in mine.items()
    }


@pytest.mark.slow
def test_an_env_that_cannot_be_built_fails_its_episodes_as_locally(ray_cluster, tmp_path):
    # accepted at load (a keyword of the env), refused by the env's constructor: the worker's
    # warm-up build fails too, and must leave it to the episodes, as the local executor does
    suite = parse_suite(
        {
            "name": "badenv",
            "agents": ["random"],
            "games": {
                "2048": {"episodes": 2, "max_steps": 3},
                "diplomacy": {"episodes": 1, "seats": ["france"], "opponents": "random",
                              "env_kwargs": {"max_phases": -1}},
            },
        }
    )  # fmt: skip
    by_local = run_suite(suite, tmp_path / "local")
    by_ray = run_suite(suite, tmp_path / "ray", executor=RayExecutor(workers=2))
    assert (by_local.ran, by_local.failed) == (by_ray.ran, by_ray.failed) == (3, 1)
    mine, theirs = _records(tmp_path / "local"), _records(tmp_path / "ray")
    failed = theirs["badenv--random--diplomacy--france--s0"]
    assert failed["error"] == "ValueError: max_phases must be >= 1 and negotiation_rounds >= 0"
    assert {k: without_timings(v) for k, v in theirs.items()} == {
        k: without_timings(v) for k, v in mine.items()
    }


@pytest.mark.slow
def test_a_worker_that_dies_fails_its_episode_and_the_run_goes_on(ray_cluster, tmp_path):
    suite = _flaky_suite(crash=True, concurrency=1)  # one in flight: only the crash is lost
    summary = run_suite(suite, tmp_path, executor=RayExecutor(workers=2))
    assert (summary.ran, summary.failed) == (4, 1)
    records = _records(tmp_path)
    crashed = records["flaky--flaky--2048--player--s1"]
    assert crashed["status"] == "failed"
    assert "Actor" in crashed["error"].split(":")[0]  # Ray's ActorDiedError, named
    assert crashed["traceback"]
    # the episodes after the crash ran on the worker that replaced it
    ok = [r for r in records.values() if r["status"] == "ok"]
    assert sorted(r["seed"] for r in ok) == [0, 2, 3]
    assert all((tmp_path / r["trajectory"]).is_file() for r in ok)


@pytest.mark.slow
def test_serial_workers_make_the_local_records(ray_cluster, tmp_path):
    """As many workers as episodes in flight: plain actors, each with one episode queued."""
    suite = _flaky_suite(concurrency=2)  # the episode of seed 1 raises: a failed record
    by_local = run_suite(suite, tmp_path / "local")
    executor = RayExecutor(workers=2)
    by_ray = run_suite(suite, tmp_path / "ray", executor=executor)
    assert executor.last_layout == {"workers": 2, "serial": True}
    assert (by_ray.ran, by_ray.failed) == (by_local.ran, by_local.failed) == (4, 1)
    mine, theirs = _records(tmp_path / "local"), _records(tmp_path / "ray")
    assert {k: without_timings(v) for k, v in theirs.items()} == {
        k: without_timings(v) for k, v in mine.items()
    }
    assert _mcaps(tmp_path / "ray") == _mcaps(tmp_path / "local")


@pytest.mark.slow
def test_cli_bench_runs_on_ray_and_checks_its_flags(ray_cluster, tmp_path, capsys):
    argv = ["bench", "--suite", "smoke", "--agents", "random", "--games", "2048,candy",
            "--run-dir", str(tmp_path), "--quiet", "--no-plots"]  # fmt: skip
    assert main([*argv, "--executor", "ray", "--ray-workers", "2"]) == 0
    assert len(_records(tmp_path)) == 4
    out, err = capsys.readouterr()
    assert "| random |" in out and "4 episode(s) run" in err
    assert main([*argv, "--ray-workers", "2"]) == 2  # without --executor ray
    assert "--ray-workers need --executor ray" in capsys.readouterr().err
    argv[argv.index(str(tmp_path))] = str(tmp_path / "b")
    assert main([*argv, "--executor", "ray", "--ray-workers", "5"]) == 2
    assert "5 workers of 1 CPU each need 5 CPUs; the cluster has 2" in capsys.readouterr().err


def test_without_ray_the_executor_says_what_to_install(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # as if the extra were not installed
    with pytest.raises(ImportError, match=r"pip install 'cosplay\[ray\]'"):
        RayExecutor()
    with pytest.raises(ImportError, match=r"pip install 'cosplay\[ray\]'"):
        resolve_executor("ray")
    rc = main(["bench", "--suite", "smoke", "--agents", "random", "--games", "2048",
               "--run-dir", str(tmp_path), "--quiet", "--executor", "ray"])  # fmt: skip
    assert rc == 2
    assert RAY_MISSING in capsys.readouterr().err
    assert not (tmp_path / "records").exists()  # nothing ran


def test_executor_arguments_are_checked():
    with pytest.raises(ValueError, match="executor must be one of local, ray"):
        resolve_executor("dask")
    assert type(resolve_executor("local")).__name__ == "LocalExecutor"
    pytest.importorskip("ray")
    with pytest.raises(ValueError, match="workers must be a positive integer"):
        RayExecutor(workers=0)
    with pytest.raises(ValueError, match="cpus_per_worker must be > 0"):
        RayExecutor(cpus_per_worker=0)
    assert issubclass(RayExecutorError, RuntimeError)
