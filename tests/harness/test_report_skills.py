"""The skill-reusability table in the harness report, from a bank built on a harness run."""

from __future__ import annotations

from cosplay_agents.cli import main
from cosplay_agents.core.trajectory import iter_trajectories
from cosplay_agents.harness.report.build import build_report
from cosplay_agents.harness.report.skills import skill_tables
from cosplay_agents.harness.report.tables import to_csv, to_markdown
from cosplay_agents.harness.run.runner import run_suite
from cosplay_agents.harness.suite.load import parse_suite
from cosplay_agents.skills import SkillBank, reusability


def _run(tmp_path):
    suite = parse_suite(
        {
            "name": "sk",
            "agents": ["scripted"],
            "games": {"2048": {"episodes": 6, "max_steps": 60}, "candy": {"episodes": 1}},
        }
    )
    run_suite(suite, tmp_path)
    return tmp_path


def test_bank_from_run_reaches_the_report(tmp_path, capsys):
    run = _run(tmp_path / "run")
    trajectory = next(t for t in iter_trajectories(run) if t.game == "2048")
    final = trajectory.meta["final_predicates"]["player"]
    assert set(final) == set(trajectory.steps[-1].predicates)  # state after the last action
    # a bank is per game: a run with two games needs --game
    new_bank = run / "skills" / "2048.json"
    assert main(["skills", str(new_bank), "--update", str(run)]) == 2
    assert "several games (2048, candy); pass --game" in capsys.readouterr().err
    assert main(["skills", str(new_bank), "--update", str(run), "--game", "2048"]) == 0
    capsys.readouterr()
    bank = SkillBank.load(new_bank)
    assert bank.game == "2048" and bank.active_skills()
    assert main(["skills", str(new_bank), "--update", str(run), "--game", "candy"]) == 2
    assert "is the bank of '2048', not 'candy'" in capsys.readouterr().err

    report = build_report(run)
    row = reusability(bank)
    ((label, cells),) = report.tables["skills"].rows
    assert label == "2048"
    assert cells["skills"] == row["skills"] and cells["gini"] == row["gini"]
    growth = report.tables["skills_growth_2048"]
    assert [r[0] for r in growth.rows] == ["1"]
    names = {p.name for p in (run / "report").iterdir()}
    assert {"skills.md", "skills.csv", "skills.tex", "skills_growth_2048.md"} <= names
    assert "skills_growth_2048.png" in names
    markdown = report.markdown()
    assert "**Skill reusability statistics" in markdown
    assert "| Game | #Skills | #Cats | Avg. Clauses | Tot. Sub-Ep | Max Inst |" in markdown
    assert f"| 2048 | {row['skills']} | {row['categories']} |" in markdown
    assert main(["report", str(run), "--no-plots"]) == 0
    assert "| Update | Discovered | Active | Merged | Split | Retired |" in capsys.readouterr().out


def test_skill_table_exact_and_bad_bank_reported(tmp_path):
    good = SkillBank(game="tetris")
    good.save(tmp_path / "tetris.json")
    (tmp_path / "bad.json").write_text("{oops")
    tables, plots, errors = skill_tables([tmp_path / "tetris.json", tmp_path / "bad.json"])
    assert plots == [] and list(errors) == [str(tmp_path / "bad.json")]
    assert "corrupt JSON" in errors[str(tmp_path / "bad.json")]
    assert to_markdown(tables["skills"]).splitlines()[2:] == [
        "| Game | #Skills | #Cats | Avg. Clauses | Tot. Sub-Ep | Max Inst | Avg. Inst | Gini "
        "| Avg. Ver | Avg. Episodes |",
        "|:---|:---:|:---:|:---:|:---:|:---:|:---:|:---:|:---:|:---:|",
        "| tetris | 0 | 0 | 0.00 | 0 | 0 | 0.0 | 0.000 | 0.0 | 0.0 |",
    ]
    assert to_csv(tables["skills"]).startswith("game,#Skills mean,#Skills ci95,#Skills n,")
