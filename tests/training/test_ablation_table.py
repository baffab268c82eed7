"""The ablation table: one return column for single-player games, per-seat columns otherwise."""

from __future__ import annotations

import json
from pathlib import Path

from cosplay_agents.training.evaluate.ablation import ablation_table


def _write(folder: Path, name: str, **record: object) -> None:
    (folder / f"{name}.json").write_text(json.dumps({"status": "ok", **record}))


def test_avalon_rows_show_win_rate_per_role_and_name_the_opponents(tmp_path: Path) -> None:
    bots = {"player_1": "scripted"}
    for i, (role, won) in enumerate([("merlin", True), ("merlin", False), ("assassin", True)]):
        seat = f"player_{i}"
        usage = {seat: {"counts": {"decisions": 10, "fallbacks": 3 * i}}}  # 0, 3, 6 of 10
        _write(tmp_path, f"full-{i}", agent="full", seat=seat, opponents=bots, usage=usage,
               outcome={"role": role, "won": won})  # fmt: skip
    _write(tmp_path, "base-0", agent="base", seat="player_0", opponents=bots,
           outcome={"role": "minion", "won": False})  # fmt: skip
    _write(tmp_path, "failed", agent="full", seat="player_3", status="failed")
    lines = ablation_table(tmp_path, "avalon").splitlines()
    assert lines[0] == (
        "| Model (avalon, win rate % per role) | Merlin | Servant | Assassin | Minion "
        "| fallback % | n |"
    )
    assert "| Base model | n/a | n/a | n/a | 0.0 | - | 1 |" in lines  # a baseline counts none
    # merlin: 100 and 0 -> mean 50, t(0.975, 1) * sd / sqrt(2) = 635.3: clipped to [0, 100]
    # fallbacks pooled over the row's own seats: 9 of 30 decisions
    assert (
        "| COS-PLAY (full co-evolution) | 50.0 [0.0, 100.0] | n/a | 100.0 | n/a | 30.0 | 3 |"
        in lines
    )
    assert "Opponents in every other seat: scripted." in lines


def test_diplomacy_rows_show_final_centres_per_power(tmp_path: Path) -> None:
    for i, (power, centres) in enumerate([("france", 5), ("france", 7), ("turkey", 3)]):
        _write(tmp_path, f"sft-{i}", agent="sft_no_skills", seat=power,
               opponents={"austria": "random"}, outcome={"centres": centres})  # fmt: skip
    table = ablation_table(tmp_path, "diplomacy")
    row = next(line for line in table.splitlines() if line.startswith("| SFT w/o Skill"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    powers = ["austria", "england", "france", "germany", "italy", "russia", "turkey"]
    got = dict(zip(powers, cells[1:8], strict=True))
    # 5 and 7 -> 6 ± 12.7, whose low end is clipped to the 0 centres a power can hold
    assert got["france"] == "6.0 [0.0, 18.7]" and got["turkey"] == "3.0" and got["austria"] == "n/a"
    assert cells[-2:] == ["-", "3"] and "Opponents in every other seat: random." in table


def test_single_player_rows_keep_one_return_column(tmp_path: Path) -> None:
    usage = {"player": {"counts": {"decisions": 4, "fallbacks": 1}}}
    _write(tmp_path, "a", agent="full", seat="player", usage=usage, **{"return": 10.0})
    _write(tmp_path, "b", agent="full", **{"return": 14.0})
    table = ablation_table(tmp_path, "2048")
    assert table.splitlines()[0] == "| Model | 2048 | fallback % | n |"
    # a score is >= 0; one record counted 1 fallback in 4 decisions, the other none
    assert "| COS-PLAY (full co-evolution) | 12.0 [0.0, 37.4] | 25.0 | 2 |" in table
