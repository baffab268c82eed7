import math

from cosplay_agents.harness.report.build import build_tables
from cosplay_agents.harness.report.stats import Summary
from cosplay_agents.harness.report.tables import Column, Table, to_csv, to_latex, to_markdown


def _table():
    columns = [
        Column("a", "2048", "Reward", "Single-Player"),
        Column("avg", "Avg.", "Reward", "Single-Player"),
        Column("sc", "Diplomacy", "Mean SC", "Multi-Player", decimals=2),
    ]
    table = Table("main", "Caption.", columns)
    table.rows.append(("x_1", {"a": Summary(10.0, 2.5, 7.5, 12.5, 4), "avg": 10.0, "sc": None}))
    nan = math.nan
    table.rows.append(
        (
            "y",
            {
                "a": Summary(4.0, nan, nan, nan, 1),
                "avg": 4.0,
                "sc": Summary(3.5, 0.25, 3.25, 3.75, 8),
            },
        )
    )
    return table


def test_markdown_exact():
    assert to_markdown(_table()) == (
        "**Caption.**\n"
        "\n"
        "| Model | 2048 Reward | Avg. Reward | Diplomacy Mean SC |\n"
        "|:---|:---:|:---:|:---:|\n"
        "| x_1 | **10.0 ± 2.5** (n=4) | **10.0** | - |\n"
        "| y | 4.0 (n=1) | 4.0 | 3.50 ± 0.25 (n=8) |\n"
    )


def test_csv_exact():
    assert to_csv(_table()) == (
        "model,2048 Reward mean,2048 Reward ci95,2048 Reward n,2048 Reward low,2048 Reward high,"
        "Avg. Reward mean,Avg. Reward ci95,Avg. Reward n,Avg. Reward low,Avg. Reward high,"
        "Diplomacy Mean SC mean,Diplomacy Mean SC ci95,Diplomacy Mean SC n,Diplomacy Mean SC low,"
        "Diplomacy Mean SC high\n"
        "x_1,10,2.5,4,7.5,12.5,10,,,,,,,,,\n"
        "y,4,,1,,,4,,,,,3.5,0.25,8,3.25,3.75\n"
    )


def test_latex_exact():
    assert to_latex(_table()) == (
        "\\begin{tabular}{lcc|c}\n"
        "\\toprule\n"
        " & \\multicolumn{2}{c|}{\\textbf{Single-Player}} & "
        "\\multicolumn{1}{c}{\\textbf{Multi-Player}} \\\\\n"
        "\\cmidrule(lr){2-3}\\cmidrule(lr){4-4}\n"
        "\\textbf{Model} & \\makecell{\\textbf{2048}\\\\ \\textbf{Reward} $\\uparrow$} & "
        "\\makecell{\\textbf{Avg.}\\\\ \\textbf{Reward} $\\uparrow$} & "
        "\\makecell{\\textbf{Diplomacy}\\\\ \\textbf{Mean SC} $\\uparrow$} \\\\\n"
        "\\midrule\n"
        "x\\_1 & $\\bm{10.0 \\pm 2.5}$ {\\scriptsize ($n{=}4$)} & $\\bm{10.0}$ & -- \\\\\n"
        "y & $4.0$ {\\scriptsize ($n{=}1$)} & $4.0$ & "
        "$3.50 \\pm 0.25$ {\\scriptsize ($n{=}8$)} \\\\\n"
        "\\bottomrule\n"
        "\\end{tabular}\n"
    )


def _rec(agent, game, seat, value, **outcome):
    return {
        "agent": agent,
        "game": game,
        "seat": seat,
        "status": "ok",
        "return": value,
        "length": 10,
        "score": value,
        "outcome": outcome,
    }


def test_build_tables_paper_layouts():
    records = [
        _rec("a", "2048", "player", 100.0),
        _rec("a", "2048", "player", 200.0),
        _rec("a", "tetris", "player", 50.0),
        _rec("a", "avalon", "player_0", 1.0, role="merlin", side="good", won=True),
        _rec("a", "avalon", "player_1", 0.0, role="assassin", side="evil", won=False),
        _rec("a", "diplomacy", "france", 0.3, supply_centers=5),
        _rec("a", "diplomacy", "france", 0.2, supply_centers=3),
        {"agent": "a", "game": "2048", "seat": "player", "status": "failed"},
    ]
    tables, failed = build_tables(records)
    assert failed == 1
    ((label, main),) = tables["main"].rows
    assert label == "a"
    assert main["2048"].mean == 150.0 and main["2048"].n == 2
    assert main["avg"] == 100.0  # mean of the per-game means (150, 50)
    assert main["norm"] is None  # no scripted row to normalise by
    assert main["avalon"].mean == 50.0
    assert main["diplomacy"].mean == 4.0
    avalon = tables["avalon"].rows[0][1]
    assert avalon["merlin"].mean == 100.0 and avalon["assassin"].mean == 0.0
    assert avalon["good"].mean == 100.0 and avalon["evil"].mean == 0.0
    assert avalon["servant"] is None
    diplomacy = tables["diplomacy"].rows[0][1]
    assert diplomacy["france"].mean == 4.0 and diplomacy["austria"] is None
    assert [c.key for c in tables["avalon"].columns] == [
        "merlin", "servant", "good", "assassin", "minion", "evil", "overall",
    ]  # fmt: skip


def test_avalon_latex_has_the_papers_three_header_rows():
    records = [_rec("a", "avalon", "player_0", 1.0, role="merlin", side="good", won=True)]
    tex = to_latex(build_tables(records)[0]["avalon"]).splitlines()
    assert tex[0] == "\\begin{tabular}{lccc|ccc|c}"
    assert tex[2] == (
        " & \\multicolumn{6}{c|}{\\textbf{Avalon}} & \\multicolumn{1}{c}{\\textbf{Overall}} \\\\"
    )
    assert tex[3] == "\\cmidrule(lr){2-7}\\cmidrule(lr){8-8}"
    assert tex[4] == (
        " & \\multicolumn{3}{c|}{\\textbf{Good}} & \\multicolumn{3}{c|}{\\textbf{Evil}} & "
        "\\multicolumn{1}{c}{\\textbf{Overall}} \\\\"
    )
    assert tex[5] == "\\cmidrule(lr){2-4}\\cmidrule(lr){5-7}\\cmidrule(lr){8-8}"
    n1 = " {\\scriptsize ($n{=}1$)}"
    assert tex[-3] == f"a & $100.0${n1} & -- & $100.0${n1} & -- & -- & -- & $100.0${n1} \\\\"


def test_note_renders_under_the_markdown_caption_and_as_a_latex_comment():
    table = _table()
    table.note = "Opponents: scripted."
    assert to_markdown(table).startswith(
        "**Caption.**\n\nOpponents: scripted.\n\n| Model | 2048 Reward |"
    )
    assert to_latex(table).endswith("\\end{tabular}\n% Opponents: scripted.\n")
    assert to_csv(table) == to_csv(_table())  # a grid stays a grid


def _against(agent, game, seat, described=None, fallbacks=None, **outcome):
    record = _rec(agent, game, seat, 1.0, **outcome)
    seats = ["a", "b"]
    if described is None:  # a record written before opponents had options
        record["opponents"] = dict.fromkeys(seats, "scripted")
    else:
        record["opponents"] = dict.fromkeys(seats, described["name"])
        record["opponent_agents"] = dict.fromkeys(seats, described)
    if fallbacks is not None:
        record["opponent_fallbacks"] = {"fallbacks": fallbacks[0], "decisions": fallbacks[1]}
    return record


LLM = {"name": "cosplay", "label": "cosplay (openai:m)", "options": {}, "model": "openai:m"}
WON = {"role": "merlin", "side": "good", "won": True}


def test_multiplayer_tables_name_their_opponents():
    old = [_against("a", "avalon", "player_0", **WON), _against("a", "diplomacy", "france")]
    tables, _ = build_tables(old)
    assert tables["avalon"].note == "Opponents: scripted."
    assert tables["diplomacy"].note == "Opponents: scripted."
    assert tables["main"].note == tables["summary"].note == ""
    llm = [
        _against("a", "avalon", "player_0", LLM, (3, 10), **WON),
        _against("b", "avalon", "player_1", LLM, (1, 6), **WON),
    ]
    tables, _ = build_tables(llm)
    assert (
        tables["avalon"].note == "Opponents: cosplay (openai:m) (fell back in 4 of 16 decisions)."
    )
    assert tables["diplomacy"].note == ""  # no Diplomacy records, no rows
    mixed = [*llm, _against("c", "avalon", "player_2", **WON)]
    assert build_tables(mixed)[0]["avalon"].note == (
        "Opponents: a vs cosplay (openai:m) (fell back in 3 of 10 decisions); "
        "b vs cosplay (openai:m) (fell back in 1 of 6 decisions); c vs scripted."
    )
