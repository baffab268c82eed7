"""``cosplay skills BANK`` through the main CLI, on a bank the pipeline built."""

from __future__ import annotations

from pathlib import Path

from skillsynth import make_trajectory

from cosplay_agents.cli import main
from cosplay_agents.core.trajectory import write_mcap
from cosplay_agents.skills import SkillBank, SkillBankAgent


def test_skills_command_prints_tables_and_plot(tmp_path: Path, capsys):
    agent = SkillBankAgent()
    agent.update([make_trajectory(s)[0] for s in range(4)])
    bank_path = agent.bank.save(tmp_path / "bank.json")
    plot = tmp_path / "growth.png"
    assert main(["skills", str(bank_path), "--plot", str(plot), "--skills"]) == 0
    out = capsys.readouterr().out
    assert "| Game | #Skills | #Cats |" in out and "| synthetic | " in out
    assert "| Update | Discovered | Active |" in out and "| 1 | " in out
    assert "S0001 v1" in out
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_skills_command_updates_from_run_dir(tmp_path: Path, capsys):
    for seed in range(4):
        traj = make_trajectory(seed)[0]
        write_mcap(tmp_path / "run" / f"{traj.episode_id}.mcap", traj)
    bank_path = tmp_path / "bank.json"
    assert main(["skills", str(bank_path), "--update", str(tmp_path / "run")]) == 0
    assert "updated" in capsys.readouterr().out
    bank = SkillBank.load(bank_path)
    assert bank.updates == 1 and len(bank.active_skills()) >= 5


def test_skills_command_reports_bad_bank(tmp_path: Path, capsys):
    bad = tmp_path / "bank.json"
    bad.write_text("{oops")
    assert main(["skills", str(bad)]) == 2
    assert "corrupt JSON" in capsys.readouterr().err
