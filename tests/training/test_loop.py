"""The co-evolution loop end to end on 2048 with the tiny model, and its resume by checkpoint."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from run_helpers import clock_free

from cosplay_agents.core.records import DecisionRecord
from cosplay_agents.core.trajectory import Step


def test_episode_reward_shapes_contract_progress_and_switches() -> None:
    from cosplay_agents.training.credit.rewards import ActionTakingWeights
    from cosplay_agents.training.loop import episode_reward

    def step(t: int, reward: float, score: int, skill: str | None) -> Step:
        extras = DecisionRecord("cosplay", "2048", t, skill=skill).as_dict() if skill else {}
        return Step(t, "player", "", 0, "up", reward, {"score": score}, extras=extras)

    steps = [
        step(0, 0.0, 0, "S1"),
        step(1, 4.0, 0, "S1"),
        step(2, 0.0, 4, "S2"),
        step(3, 0, 4, None),
    ]
    contracts = {"S1": frozenset({"+score:up"}), "S2": frozenset({"+score:up"})}
    got = episode_reward(steps, contracts, ActionTakingWeights())
    # t0: no progress (-0.02); t1: +4 env, contract done (0.1 * (1 + 3)); t2: switch (-0.05)
    # and no progress (-0.02); t3: no skill, no shaping
    assert got == pytest.approx(-0.02 + 4.0 + 0.4 - 0.05 - 0.02)


@pytest.mark.local
@pytest.mark.slow
def test_coevolve_runs_writes_artefacts_and_resumes(tmp_path: Path) -> None:
    pytest.importorskip("torch")
    from cosplay_agents.training.loop import CoevolveConfig, coevolve
    from cosplay_agents.training.optim.adapters import LoraSettings

    def config(iterations: int) -> CoevolveConfig:
        return CoevolveConfig(
            game="2048",
            run_dir=tmp_path,
            model="tiny",
            iterations=iterations,
            episodes_per_iteration=2,
            checkpoint_interval=5,
            group_size=2,
            group_states=2,
            lookahead=1,
            max_steps=3,
            validation_seeds=(100_000,),
            eval_seeds=(200_000,),
            sft_episodes=1,
            sft_epochs=1,
            lora=LoraSettings(r=4, alpha=8),
        )

    lines: list[str] = []
    coevolve(config(1), log=lines.append)
    ck = tmp_path / "checkpoints"
    assert (ck / "latest").read_text().strip() == "iter-0001"
    assert {p.name for p in ck.iterdir()} >= {"iter-0000", "iter-0001"}
    assert (tmp_path / "plots" / "curves.png").stat().st_size > 0
    assert (tmp_path / "plots" / "bank_growth.png").stat().st_size > 0
    assert len(list((tmp_path / "rollouts" / "iter-0001").glob("*.mcap"))) == 2
    summary = coevolve(config(2), log=lines.append)
    assert "resumed from iter-0001" in lines
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert [m["iteration"] for m in metrics] == [0, 1, 2]
    cold = metrics[0]["sft_examples_per_adapter"]
    assert set(cold) == {"skill_retrieval", "action_taking", "segmentation", "contract", "curator"}
    assert cold["action_taking"] == 3  # one teacher episode of three decisions
    assert sum(cold.values()) == metrics[0]["sft_examples"]
    assert summary["best"]["iteration"] in (0, 1, 2)
    assert summary["eval_seeds"] == [200_000]
    assert metrics[1]["decisions"] == 6  # 2 rollouts x 3 decisions
    assert metrics[1]["groups"]["groups"] == 2 and metrics[1]["groups"]["samples"] == 4
    assert metrics[1]["grpo"]["action_taking"]["samples"] >= 4  # the groups (+ retrievals)
    assert "bank_groups" in metrics[1]["grpo"] and "llm" in metrics[1]["bank"]
    config_json = json.loads((tmp_path / "config.json").read_text())
    derived = config_json["derived"]
    assert derived["horizon"] == {"steps": 3, "env_cap": 200, "reduced": True}
    assert derived["reply_budget"]["tokens"] >= derived["reply_budget"]["needed"] > 10
    assert any(line.startswith("reduced horizon: 3 steps of the env's 200") for line in lines)
    # checkpoints: cold start, iteration 1 (always) and the last one, whatever the interval
    assert {p.name for p in ck.iterdir()} >= {"iter-0000", "iter-0001", "iter-0002"}

    from cosplay_agents.training.evaluate.ablation import ROWS, run_ablations

    table = run_ablations(tmp_path, log=lambda line: None)
    records = [p for p in (tmp_path / "ablation").rglob("*.json") if "records" in str(p)]
    assert len(records) == len(ROWS)  # seven rows x one evaluation seed, all through the harness
    for label in ROWS.values():
        assert f"| {label} |" in table
    assert "n/a" not in table


def test_config_rejects_overlapping_seeds_and_reads_teacher_mcaps(tmp_path: Path) -> None:
    from cosplay_agents.core.trajectory import Trajectory, write_mcap
    from cosplay_agents.training.loop import CoevolveConfig
    from cosplay_agents.training.rollout.episodes import recorded_trajectories

    with pytest.raises(ValueError, match=r"disjoint from the evaluation seeds; both hold \[7\]"):
        CoevolveConfig("2048", tmp_path, validation_seeds=(5, 7), eval_seeds=(7, 8))
    with pytest.raises(ValueError, match="overlap"):
        CoevolveConfig("2048", tmp_path, validation_seeds=(1,), eval_seeds=(9,)).train_seeds(0)
    assert CoevolveConfig("2048", tmp_path).train_seeds(2) == list(range(16, 24))  # Table 4: 8
    for bad in (0, -2.0, True):
        with pytest.raises(ValueError, match="sft_decision_weight must be a number > 0"):
            CoevolveConfig("2048", tmp_path, sft_decision_weight=bad)
    steps = [Step(0, "player", "", 0, "up", 1.0, {"score": 0})]
    write_mcap(tmp_path / "a" / "x.mcap", Trajectory("x", "2048", 3, {"player": "m"}, steps))
    write_mcap(
        tmp_path / "a" / "b" / "y.mcap", Trajectory("y", "tetris", 4, {"player": "m"}, steps)
    )
    got = recorded_trajectories([str(tmp_path / "a")], "2048")
    assert [(t.episode_id, t.seed) for t in got] == [("x", 3)]
    with pytest.raises(FileNotFoundError, match="no candy trajectory"):
        recorded_trajectories([str(tmp_path / "a")], "candy")
    with pytest.raises(FileNotFoundError, match="do not exist"):
        recorded_trajectories([str(tmp_path / "missing")], "2048")


@pytest.mark.local
@pytest.mark.slow
def test_a_run_killed_between_checkpoints_resumes_to_the_uninterrupted_result(
    tmp_path: Path,
) -> None:
    pytest.importorskip("torch")
    from cosplay_agents.training.loop import CoevolveConfig, coevolve
    from cosplay_agents.training.optim.adapters import LoraSettings

    def config(run_dir: Path) -> CoevolveConfig:
        return CoevolveConfig(
            game="2048", run_dir=run_dir, model="tiny", iterations=3, episodes_per_iteration=1,
            checkpoint_interval=5, group_size=2, group_states=2, lookahead=1, max_steps=3,
            validation_seeds=(100_000,), eval_seeds=(200_000,), sft_episodes=1, sft_epochs=1,
            bank_sft_episodes=2, lora=LoraSettings(r=4, alpha=8),
        )  # fmt: skip

    whole = coevolve(config(tmp_path / "whole"), log=lambda line: None)

    class Killed(Exception):
        pass

    def kill_after_iteration_2(line: str) -> None:
        if line.startswith("iter 2:"):
            raise Killed

    with pytest.raises(Killed):
        coevolve(config(tmp_path / "killed"), log=kill_after_iteration_2)
    lines: list[str] = []
    resumed = coevolve(config(tmp_path / "killed"), log=lines.append)
    assert any(line.startswith("resumed from iter-") for line in lines)
    assert resumed == whole
    metrics = [json.loads((tmp_path / d / "metrics.json").read_text()) for d in ("whole", "killed")]
    assert clock_free(metrics[0]) == clock_free(metrics[1])


def test_the_coevolve_command_takes_the_cold_start_decision_weight(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("torch")
    from run_helpers import coevolve_parser

    from cosplay_agents.training.cli import _build_config, coevolve_command

    parser = coevolve_parser()
    base = ["--game", "2048", "--run-dir", str(tmp_path), "--threads", "1"]
    assert _build_config(parser.parse_args(base), {}).sft_decision_weight == 10.0
    weighted = parser.parse_args([*base, "--sft-decision-weight", "3"])
    assert _build_config(weighted, {}).sft_decision_weight == 3.0
    assert coevolve_command(parser.parse_args([*base, "--sft-decision-weight", "0"])) == 2
    assert "sft_decision_weight must be a number > 0, got 0.0" in capsys.readouterr().err
    assert not (tmp_path / "checkpoints").exists()  # refused before anything ran
