"""``cosplay compare``: pairing, paired intervals, fallback rates and settings (hand-made runs)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from cosplay_agents.cli import main
from cosplay_agents.core.records import DecisionRecord
from cosplay_agents.core.trajectory import Step, Trajectory, write_mcap
from cosplay_agents.explorer import compare_runs, load_run, render_comparison
from cosplay_agents.harness.report.stats import t_ci
from cosplay_agents.harness.run.records import record_path, trajectory_path, write_json_atomic


def _record(run: Path, agent: str, game: str, seat: str, seed: int, ret: float, **extra: Any):
    episode_id = (
        f"s--{agent.replace(' ', '_').replace('(', '').replace(')', '')}--{game}--{seat}--s{seed}"
    )
    record = {
        "version": 1,
        "episode_id": episode_id,
        "fingerprint": "f",
        "agent": agent,
        "agent_name": agent.split(" ")[0],
        "game": game,
        "seat": seat,
        "seed": seed,
        "status": "ok",
        "return": ret,
        "score": ret,
        "length": 4,
        "outcome": {},
        "suite": "s",
        "max_steps": 4,
        **extra,
    }
    write_json_atomic(record_path(run, episode_id), record)
    return record


def _usage(fallbacks: int, decisions: int, seat: str = "player") -> dict[str, Any]:
    counts = {"decisions": decisions, "fallbacks": fallbacks}
    return {seat: {"calls": decisions, "by_adapter": {"base": {}}, "counts": counts}}


@pytest.fixture
def two_runs(tmp_path: Path) -> tuple[Path, Path]:
    a, b = tmp_path / "a", tmp_path / "b"
    for seed, ret in enumerate([10.0, 20.0, 30.0, 40.0]):
        _record(
            a,
            "cosplay (x)",
            "2048",
            "player",
            seed,
            ret,
            agent_options={"llm": "openai:x"},
            usage=_usage(seed, 10),
        )
        _record(a, "scripted", "2048", "player", seed, 100.0)
    for seed, ret in zip([1, 2, 3, 4], [25.0, 30.0, 45.0, 50.0], strict=True):
        _record(
            b,
            "cosplay (y)",
            "2048",
            "player",
            seed,
            ret,
            agent_options={"llm": "openai:y"},
            usage=_usage(0, 10),
        )
    _record(a, "random", "avalon", "player_0", 0, 0.0, outcome={"won": True})
    _record(b, "random", "avalon", "player_0", 0, 0.0, outcome={"won": False})
    return a, b


def test_pairs_share_game_seat_and_seed_and_agents_match_by_registry_name(two_runs):
    comp = compare_runs(load_run(two_runs[0]), load_run(two_runs[1]))
    by_game = {g.game: g for g in comp.groups}
    g = by_game["2048"]
    assert (g.agent_a, g.agent_b, g.agent) == (
        "cosplay (x)",
        "cosplay (y)",
        "cosplay (x) -> cosplay (y)",
    )
    assert [(p.seed, p.value_a, p.value_b) for p in g.pairs] == [
        (1, 20.0, 25.0),
        (2, 30.0, 30.0),
        (3, 40.0, 45.0),
    ]
    assert (g.only_a, g.only_b) == (1, 1)
    assert g.diff == t_ci([5.0, 0.0, 5.0])
    # only the paired episodes count: A fell back 1 + 2 + 3 times in 30 decisions
    assert (g.fallbacks_a, g.fallbacks_b) == ((6, 30), (0, 30))
    assert g.settings == [("agent_options.llm", "openai:x", "openai:y")]
    assert comp.unmatched_a == [("2048", "scripted")] and comp.unmatched_b == []
    avalon = by_game["avalon"]
    assert (avalon.metric, avalon.pairs[0].value_a, avalon.pairs[0].value_b) == (
        "Win Rate",
        100.0,
        0.0,
    )
    assert avalon.fallbacks_a is None and avalon.settings == []


def test_the_printed_comparison(two_runs):
    comp = compare_runs(load_run(two_runs[0]), load_run(two_runs[1]))
    text = render_comparison(comp)
    # diffs 5, 0, 5: mean 3.33, t(0.975, 2) * sd / sqrt(3) = 4.303 * 2.887 / 1.732 = 7.17
    row = (
        "| 2048 | cosplay (x) -> cosplay (y) | Reward | 3 | 30.0 | 33.3 | +3.33 ± 7.17 | "
        "[-3.84, 10.5] | 20.0% (6/30) | 0.0% (0/30) |"
    )
    assert row in text.splitlines()
    assert "| avalon | random | Win Rate | 1 | 100.0 | 0.00 | -100.0 | - | - | - |" in text
    assert "- 2048 / cosplay (x) -> cosplay (y): 1 only in A, 1 only in B" in text
    assert "- only in A: 2048 / scripted" in text
    assert (
        "- agent_options.llm: A openai:x | B openai:y (2048 / cosplay (x) -> cosplay (y))" in text
    )


def test_cli_compare_prints_each_run_against_the_first(two_runs, capsys):
    a, b = two_runs
    assert main(["compare", str(a), str(b), str(b)]) == 0
    out = capsys.readouterr().out
    assert out.count("**b (B) against a (A)**") == 2
    assert main(["compare", str(a)]) == 2
    assert "at least two run folders" in capsys.readouterr().err
    assert main(["compare", str(a), str(a.parent / "nowhere")]) == 2
    assert "is it a cosplay run folder?" in capsys.readouterr().err


def test_metric_return_and_bootstrap(two_runs):
    comp = compare_runs(
        load_run(two_runs[0]), load_run(two_runs[1]), metric="length", method="bootstrap"
    )
    g = next(g for g in comp.groups if g.game == "2048")
    assert g.metric == "Length" and [p.value_b - p.value_a for p in g.pairs] == [0.0, 0.0, 0.0]
    assert g.diff is not None and g.diff.method == "bootstrap"
    with pytest.raises(ValueError, match="unknown metric 'speed'"):
        compare_runs(load_run(two_runs[0]), load_run(two_runs[1]), metric="speed")


def test_fallbacks_are_counted_from_decision_records_when_usage_has_no_counters(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for run in (a, b):
        record = _record(run, "cosplay", "2048", "player", 0, 1.0, usage={"player": {"calls": 2}})
        steps = [
            Step(
                t,
                "player",
                "board",
                0,
                "up",
                0.0,
                {},
                extras=DecisionRecord("cosplay", "2048", t, fallback=t == 1).as_dict(),
            )
            for t in range(2)
        ]
        trajectory = Trajectory(record["episode_id"], "2048", 0, {"player": "cosplay"}, steps)
        write_mcap(trajectory_path(run, record["episode_id"]), trajectory)
    g = compare_runs(load_run(a), load_run(b)).groups[0]
    assert (g.fallbacks_a, g.fallbacks_b) == ((1, 2), (1, 2))


def test_coevolution_runs_compare_their_ablation_records_and_config(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for run, lr in ((a, 1e-4), (b, 2e-4)):
        (run / "checkpoints").mkdir(parents=True)
        (run / "config.json").write_text(json.dumps({"game": "2048", "grpo": {"lr": lr}}))
        _record(run / "ablation", "full", "2048", "player", 0, 5.0)
    comp = compare_runs(load_run(a), load_run(b))
    assert [g.agent for g in comp.groups] == ["full"]
    assert comp.run_settings == [("config.grpo.lr", "0.0001", "0.0002")]
