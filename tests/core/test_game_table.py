"""One game table resolves every game name, at every entry point, with one error message."""

from __future__ import annotations

import gymnasium as gym
import pettingzoo
import pytest

import cosplay_envs
from cosplay_agents.baselines import canonical_game, make_baseline
from cosplay_agents.cli import main
from cosplay_agents.harness.games import game_spec
from cosplay_agents.harness.run.records import iter_records
from cosplay_agents.harness.suite.load import SuiteError, load_suite, parse_suite
from cosplay_agents.training.optim.grpo_config import GAME_SCHEDULES, game_schedule
from cosplay_envs.catalog import GAMES, resolve_game

#: Every name of every game, with the key it must resolve to.
NAMES = sorted(
    {(name, key) for key, entry in GAMES.items() for name in entry.names()}
    | {(n.upper(), k) for k, e in GAMES.items() for n in e.aliases}
    | {("Super Mario", "mario"), ("candy-crush", "candy"), ("Candy", "candy")}
)


def test_the_table_lists_the_six_games_in_the_papers_order() -> None:
    assert list(GAMES) == ["2048", "tetris", "candy", "mario", "avalon", "diplomacy"]
    assert cosplay_envs.MULTI_PLAYER_IDS == ("cosplay/Avalon-v0", "cosplay/Diplomacy-v0")
    assert GAMES["diplomacy"].seats[0] == "austria" and len(GAMES["avalon"].seats) == 5
    assert "AGPLv3" in GAMES["diplomacy"].licence and GAMES["mario"].extra == "mario"


def test_registrations_come_from_the_table() -> None:
    for entry in GAMES.values():
        if entry.kind == "gym":
            assert gym.spec(entry.env_id).entry_point == entry.entry_point
        else:
            assert pettingzoo.spec("aec", entry.env_id).entry_point == entry.entry_point
    assert gym.spec("cosplay/2048-v0").max_episode_steps == 200
    assert gym.spec("cosplay/Candy-v0").kwargs == {"moves": 50}


@pytest.mark.parametrize(("name", "key"), NAMES)
def test_every_name_resolves_the_same_at_every_entry_point(name: str, key: str) -> None:
    assert resolve_game(name).key == key
    assert canonical_game(name) == key  # baselines
    assert game_spec(name).key == key  # harness
    assert game_schedule(name) is GAME_SCHEDULES[key]  # training config
    suite = parse_suite({"agents": ["random"], "games": {name: {"episodes": 1}}})
    assert [g.game for g in suite.games] == [key]  # suite TOML
    assert [g.game for g in load_suite("smoke").override(games=[name]).games] == [key]  # --games


def test_baselines_build_from_any_name() -> None:
    assert type(make_baseline("scripted", "Candy_Crush")).__name__ == "GreedyCascadePolicy"
    assert make_baseline("random", "cosplay/Tetris-v0", seed=1).name == "random"


UNKNOWN = "unknown game 'chess'; accepted: 2048 (twenty48, twenty_forty_eight, cosplay/2048-v0)"


def test_unknown_names_get_one_message_everywhere(capsys: pytest.CaptureFixture[str]) -> None:
    for resolve in (resolve_game, canonical_game, game_spec, game_schedule):
        with pytest.raises(ValueError, match="unknown game") as info:
            resolve("chess")
        assert str(info.value).startswith(UNKNOWN)
        assert "diplomacy (diplomacy_v0, cosplay/Diplomacy-v0)" in str(info.value)
    with pytest.raises(SuiteError, match=r"games\.chess: unknown game 'chess'; accepted: 2048"):
        parse_suite({"agents": ["random"], "games": {"chess": {"episodes": 1}}})
    assert main(["play", "chess"]) == 2
    assert UNKNOWN in capsys.readouterr().err


def test_cli_bench_accepts_any_name_and_rejects_unknown_ones(
    tmp_path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    args = ["bench", "--suite", "smoke", "--agents", "random", "--episodes", "1",
            "--quiet", "--no-plots", "--no-trajectories", "--max-steps", "3",
            "--run-dir", str(run)]  # fmt: skip
    assert main([*args, "--games", "Candy_Crush"]) == 0
    assert {r["game"] for r in iter_records(run)} == {"candy"}
    assert main([*args, "--games", "chess"]) == 2
    assert UNKNOWN in capsys.readouterr().err


def test_training_config_canonicalises_the_game(tmp_path) -> None:
    pytest.importorskip("torch")
    from cosplay_agents.training.loop import CoevolveConfig

    assert CoevolveConfig(game="Candy_Crush", run_dir=tmp_path).game == "candy"
    with pytest.raises(ValueError, match="unknown game 'chess'"):
        CoevolveConfig(game="chess", run_dir=tmp_path)
