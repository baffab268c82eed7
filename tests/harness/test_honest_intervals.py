"""Intervals inside the metric's range, n in every table, ties, Norm., fallback rates, plots."""

import math

import pytest

from cosplay_agents.harness.games import GAMES
from cosplay_agents.harness.report.build import build_tables
from cosplay_agents.harness.report.plots import _bars
from cosplay_agents.harness.report.stats import Summary, bootstrap_ci, summarize, t_ci
from cosplay_agents.harness.report.tables import (
    FEW_NOTE,
    Column,
    Table,
    to_csv,
    to_latex,
    to_markdown,
)

# t_{0.975, 1} * s / sqrt(2) with s = 100 / sqrt(2): the unclipped half-width of {0, 100}.
T1 = 12.706204736174707
HALF_0_100 = T1 * 50.0


def test_two_win_rates_0_and_100_give_0_to_100_not_50_pm_635():
    s = t_ci([0.0, 100.0], bounds=GAMES["avalon"].bounds)
    assert (s.mean, s.low, s.high, s.n, s.clipped) == (50.0, 0.0, 100.0, 2, True)
    assert s.half_width == pytest.approx(HALF_0_100, rel=1e-12)  # 635.31, kept for the CSV
    assert s.few


def test_unbounded_interval_is_the_plain_t_interval():
    s = t_ci([0.0, 100.0])
    assert s.low == pytest.approx(50.0 - HALF_0_100) and not s.clipped


def test_only_the_side_that_crosses_is_clipped():
    s = t_ci([1.0, 2.0, 9.0], bounds=(0.0, None))  # mean 4, s = sqrt(19), t_2 = 4.302652730
    half = 4.302652729911275 * math.sqrt(19.0) / math.sqrt(3.0)
    assert (s.low, s.high) == pytest.approx((0.0, 4.0 + half)) and s.clipped


def test_a_range_some_value_breaks_is_ignored_not_trusted():
    s = t_ci([-1.0, 5.0], bounds=(0.0, None))  # e.g. a suite with an illegal-move penalty
    assert not s.clipped and s.low < -1.0


def test_supply_centres_stay_within_34():
    s = summarize([0.0, 34.0], bounds=GAMES["diplomacy"].bounds)
    assert (s.low, s.high) == (0.0, 34.0)
    assert GAMES["diplomacy"].bounds == (0.0, 34.0) and GAMES["mario"].bounds == (None, None)


def test_bootstrap_is_scipy_seeded_and_clipped():
    values = [0.0, 0.0, 100.0, 100.0, 100.0]
    a = bootstrap_ci(values, resamples=999, seed=1, bounds=(0.0, 100.0))
    assert a == bootstrap_ci(values, resamples=999, seed=1, bounds=(0.0, 100.0))
    assert 0.0 <= a.low < a.mean < a.high <= 100.0 and a.method == "bootstrap"
    assert bootstrap_ci([3.0, 3.0]) == Summary(3.0, 0.0, 3.0, 3.0, 2, "bootstrap")


def _two(a, b):
    table = Table("t", "C.", [Column("x", "X", "Win Rate")])
    table.rows += [("a", {"x": a}), ("b", {"x": b})]
    return table


def test_clipped_few_cell_prints_its_range_n_and_flag():
    clipped = t_ci([0.0, 100.0], bounds=(0.0, 100.0))
    md = to_markdown(_two(clipped, t_ci([0.0, 0.0, 0.0])))
    assert "| a | **50.0 [0.0, 100.0]** (n=2†) |" in md
    assert "| b | 0.0 ± 0.0 (n=3) |" in md
    assert md.endswith(f"\n\n{FEW_NOTE}\n")
    tex = to_latex(_two(clipped, None))
    assert "$50.0 [0.0, 100.0]$ {\\scriptsize ($n{=}2$)$^\\dagger$}" in tex
    assert tex.endswith("% dagger: fewer than 3 episodes: the interval is shown but says little "
                        "(with n = 2 the t quantile is 12.7).\n")  # fmt: skip
    assert to_csv(_two(clipped, None)).splitlines()[1] == "a,50,635.31,2,0,100"


def test_ties_are_not_bold_unless_some_row_is_lower():
    zeros = _two(t_ci([0.0, 0.0, 0.0]), t_ci([0.0, 0.0, 0.0]))
    assert "**" not in to_markdown(zeros).split("\n", 1)[1] and zeros.best("x") is None
    three = _two(5.0, 5.0)
    three.rows.append(("c", {"x": 1.0}))
    assert to_markdown(three).count("**5.0**") == 2 and "**1.0**" not in to_markdown(three)


def _rec(agent, game, value, seat="player", counts=None, **outcome):
    record = {"agent": agent, "game": game, "seat": seat, "status": "ok", "return": value,
              "length": 10, "score": value, "outcome": outcome}  # fmt: skip
    if counts is not None:
        record["usage"] = {seat: {"counts": counts}, "other": {"counts": {"decisions": 99}}}
    return record


def test_norm_averages_each_game_as_percent_of_scripted():
    records = [
        _rec("scripted", "2048", 1000.0), _rec("scripted", "tetris", 10.0),
        _rec("x", "2048", 500.0), _rec("x", "tetris", 20.0),
    ]  # fmt: skip
    rows = dict(build_tables(records)[0]["main"].rows)
    assert rows["x"]["avg"] == 260.0  # the paper's raw mean: 2048's scale dominates
    assert rows["x"]["norm"] == 125.0  # (50% + 200%) / 2
    assert rows["scripted"]["norm"] == 100.0


def test_fallback_rate_per_llm_row_counts_the_agents_own_seat_only():
    records = [
        _rec("llm", "2048", 1.0, counts={"decisions": 10, "fallbacks": 3}),
        _rec("llm", "2048", 1.0, counts={"decisions": 10, "fallbacks": 1}),
        _rec("random", "2048", 1.0),
    ]
    table = build_tables(records)[0]["fallbacks"]
    assert table.rows == [("llm / 2048", {"decisions": 20.0, "fallbacks": 4.0, "rate": 20.0})]
    assert "| llm / 2048 | 20 | 4 | 20.0 |" in to_markdown(table)


def test_avalon_tables_give_win_rates_wilson_intervals():
    won = {"role": "merlin", "side": "good", "won": True}
    lost = {"role": "merlin", "side": "good", "won": False}
    records = [_rec("a", "avalon", 1.0, "player_0", **won), _rec("a", "avalon", 0.0, "p1", **lost)]
    tables = build_tables(records)[0]
    overall = tables["main"].rows[0][1]["avalon"]
    # 1 win of 2, z^2 = 3.8415: centre 0.5, spread 1.96 sqrt(0.125 + 0.2401) / 2.9207 = 0.4055.
    assert overall.method == "wilson" and overall.mean == 50.0
    assert (overall.low, overall.high) == pytest.approx((9.4530, 90.5470), abs=1e-3)
    assert tables["avalon"].rows[0][1]["merlin"] == overall  # both games were Merlin's
    assert "50.0 [9.5, 90.5] (n=2†)" in to_markdown(tables["main"])


def test_plot_error_bars_run_to_the_clipped_ends():
    means, errors, counts = _bars([t_ci([0.0, 100.0], bounds=(0.0, 100.0)), None])
    assert means[0] == 50.0 and math.isnan(means[1])
    assert errors == [[50.0, 0.0], [50.0, 0.0]] and counts == [2, 0]
