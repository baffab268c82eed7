"""Defaults: derived from the task (reply budget, horizon) and stated once (the config's)."""

from __future__ import annotations

from pathlib import Path

import pytest
from run_helpers import coevolve_parser

from cosplay_agents.core.adapters import DEFAULT_ADAPTERS, AdapterMap
from cosplay_agents.training.defaults import horizon, reply_budget
from cosplay_agents.training.optim.adapters import LoraSettings
from cosplay_agents.training.run_config import CoevolveConfig


def test_coevolve_without_flags_is_the_config_with_its_own_defaults(tmp_path: Path) -> None:
    from cosplay_agents.training.cli import _build_config

    parser = coevolve_parser()
    given = _build_config(parser.parse_args(["--game", "2048", "--run-dir", str(tmp_path)]))
    assert given == CoevolveConfig(game="2048", run_dir=tmp_path)
    assert _build_config(parser.parse_args(["--game", "tetris"])).run_dir == Path(
        "runs/coevolve-tetris"
    )


def test_coevolve_flags_reach_the_config_fields_they_are_named_after(tmp_path: Path) -> None:
    from cosplay_agents.training.cli import _build_config

    flags = ["--game", "avalon", "--run-dir", str(tmp_path), "--group-size", "6", "--no-skills",
             "--eval-seeds", "7-9", "--teacher-trajectories", "a.mcap", "b", "--lora-r", "4",
             "--lr", "0.001", "--adapters", "merged", "--env-kwarg", "max_rounds=3",
             "--train-opponents", "scripted", "--train-opponent-llm", "openai:m"]  # fmt: skip
    cfg = _build_config(coevolve_parser().parse_args(flags))
    assert (cfg.group_size, cfg.skills, cfg.eval_seeds) == (6, False, (7, 8, 9))
    assert cfg.teacher_trajectories == ("a.mcap", "b")
    assert cfg.lora == LoraSettings(r=4) and cfg.grpo == {"lr": 0.001}
    assert cfg.adapters == AdapterMap.merged() and cfg.env_kwargs == {"max_rounds": 3}
    assert cfg.train_opponent_options == {"llm": "openai:m"}


def test_a_bad_coevolve_flag_names_itself_and_what_it_takes(
    capsys: pytest.CaptureFixture[str],
) -> None:
    parser = coevolve_parser()
    for flag, value, said in [
        ("--group-size", "four", "argument --group-size: invalid int value: 'four'"),
        ("--eval-seeds", "x", "argument --eval-seeds: bad seed 'x'"),
        ("--adapters", "one", "argument --adapters: invalid choice: 'one'"),
    ]:
        with pytest.raises(SystemExit):
            parser.parse_args(["--game", "2048", flag, value])
        assert said in capsys.readouterr().err


def test_the_horizon_is_the_env_cap_unless_a_shorter_one_is_named() -> None:
    assert horizon("2048", None).as_dict() == {"steps": 200, "env_cap": 200, "reduced": False}
    assert horizon("Candy", None).as_dict() == {"steps": 50, "env_cap": 50, "reduced": False}
    assert horizon("tetris", 20).as_dict() == {"steps": 20, "env_cap": 200, "reduced": True}
    assert not horizon("tetris", 500).reduced
    with pytest.raises(ValueError, match="at least 1 step"):
        horizon("2048", 0)


@pytest.mark.local
def test_the_reply_budget_holds_every_teacher_reply_with_a_margin() -> None:
    pytest.importorskip("transformers")
    from cosplay_agents.training.optim.models import tiny_tokenizer

    tok = tiny_tokenizer()
    budget = reply_budget("2048", tok, DEFAULT_ADAPTERS)
    assert budget.longest_reply.startswith("INTENTION: [") and "\nACTION: " in budget.longest_reply
    needed = len(tok(budget.longest_reply, add_special_tokens=False).input_ids) + 1
    assert budget.needed == needed
    assert budget.tokens >= needed + 8  # the old default of 8 could never hold one
    with pytest.raises(ValueError, match=f"need up to {needed} .*use at least {needed}"):
        reply_budget("2048", tok, DEFAULT_ADAPTERS, requested=8)
    assert reply_budget("2048", tok, DEFAULT_ADAPTERS, requested=needed).tokens == needed
