"""The aggregate view (optional `stats` extra): IQM, stratified bootstrap CIs, profiles."""

import json
import math
import sys

import numpy as np
import pytest

pytest.importorskip("rliable", reason="the stats extra (rliable) is not installed")

from rliable import metrics  # noqa: E402

from cosplay_agents.cli import main  # noqa: E402
from cosplay_agents.harness.report import aggregate
from cosplay_agents.harness.report.aggregate import (  # noqa: E402
    X_LABEL,
    Y_LABEL,
    MissingStatsExtra,
    aggregate_table,
    iqm,
    iqm_ci,
    normalised_scores,
    plot_profiles,
    profile_figure,
)
from cosplay_agents.harness.report.build import build_report, build_tables  # noqa: E402
from cosplay_agents.harness.report.tables import to_markdown  # noqa: E402


def _rec(agent, game, value, status="ok", seed=0):
    return {"version": 1, "episode_id": f"t--{agent}--{game}--player--s{seed}",
            "fingerprint": "f", "agent": agent, "game": game, "seat": "player", "seed": seed,
            "status": status, "return": float(value), "length": 10, "outcome": {}}  # fmt: skip


# Scripted means: 2048 100, Tetris 10. Agent x, as % of them: 2048 [50, 150, 200, 0] and
# Tetris [50, 100, 300, 200]. Pooled and sorted: 0 50 50 100 150 200 200 300; the IQM drops
# the lowest and highest quarter (two each) and averages 50 100 150 200: exactly 125.
HAND = [_rec("scripted", "2048", v, seed=i) for i, v in enumerate((50.0, 150.0))]
HAND += [_rec("scripted", "tetris", v, seed=i) for i, v in enumerate((10.0, 10.0))]
HAND += [_rec("x", "2048", v, seed=i) for i, v in enumerate((50.0, 150.0, 200.0, 0.0))]
HAND += [_rec("x", "tetris", v, seed=i) for i, v in enumerate((5.0, 10.0, 30.0, 20.0))]


def test_iqm_of_a_hand_made_matrix_is_the_trimmed_mean():
    scores = normalised_scores(HAND)
    assert scores.games == ["2048", "tetris"] and scores.left_out == {}
    assert [list(s) for s in scores.scores["x"]] == [[50.0, 150.0, 200.0, 0.0],
                                                     [50.0, 100.0, 300.0, 200.0]]  # fmt: skip
    assert iqm(scores.scores["x"]) == 125.0
    # rliable's own function on its (runs x games) score matrix agrees.
    matrix = np.array([[50.0, 50.0], [150.0, 100.0], [200.0, 300.0], [0.0, 200.0]])
    assert metrics.aggregate_iqm(matrix) == 125.0
    assert iqm(scores.scores["scripted"]) == 100.0  # 50 150 100 100 -> middle 100 100


def test_normalisation_is_the_norm_columns_per_episode():
    # The mean over games of each game's mean % equals the report's Norm. cell.
    scores = normalised_scores(HAND)
    per_game = float(np.mean([s.mean() for s in scores.scores["x"]]))
    assert per_game == dict(build_tables(HAND)[0]["main"].rows)["x"]["norm"] == 131.25


def test_ci_is_reproducible_with_its_seed_and_brackets_the_iqm():
    samples = normalised_scores(HAND).scores["x"]
    a = iqm_ci(samples, resamples=2_000, seed=3)
    assert a == iqm_ci(samples, resamples=2_000, seed=3)
    assert a.method == "stratified" and a.n == 8 and a.mean == 125.0
    assert a.low <= a.mean <= a.high and a.low < a.high
    # On distinct values the ends move with the seed: it is what drives the resampling.
    spread = [np.linspace(0.0, 100.0, 16) ** p for p in (1.0, 1.1, 1.3)]
    b = iqm_ci(spread, resamples=2_000, seed=3)
    assert b == iqm_ci(spread, resamples=2_000, seed=3)
    assert (b.low, b.high) != (iqm_ci(spread, resamples=2_000, seed=4).low,
                               iqm_ci(spread, resamples=2_000, seed=4).high)  # fmt: skip


def test_resampling_stays_within_each_game():
    # Game A all 0, game B all 100: every stratified resample keeps four of each, so the IQM
    # is 50 in every one; a bootstrap over the pooled episodes would spread it from 0 to 100.
    s = iqm_ci([np.zeros(4), np.full(4, 100.0)], resamples=500, seed=0)
    assert (s.mean, s.low, s.high) == (50.0, 50.0, 50.0)


def test_a_game_with_one_episode_gives_the_iqm_without_an_interval():
    # Resampled within its game, one episode never varies: no honest interval exists.
    s = iqm_ci([np.array([40.0]), np.array([10.0, 20.0, 90.0])])
    assert s.mean == 30.0 and s.n == 4 and math.isnan(s.low) and math.isnan(s.half_width)
    records = HAND + [_rec("scripted", "candy", 4.0), _rec("x", "candy", 2.0)]
    table = aggregate_table(normalised_scores(records))
    assert table.note == (
        "No interval for scripted, x: a game with one episode has no spread to resample."
    )
    # Candy 2 / 4 = 50 %; pooled 0 50 50 50 100 150 200 200 300: trim 2 a side (int(9 / 4)),
    # mean of 50 50 100 150 200 = 110.
    assert "| x | **110.0** (n=9) |" in to_markdown(table)


def test_games_and_agents_that_cannot_be_normalised_are_left_out_with_the_reason():
    records = HAND + [_rec("scripted", "mario", -5.0), _rec("x", "mario", 3.0)]
    records += [_rec("y", "2048", 10.0)]  # no Tetris episode
    records += [_rec("x", "candy", 7.0)]  # no scripted Candy episode
    scores = normalised_scores(records)
    assert scores.games == ["2048", "tetris"] and list(scores.scores) == ["scripted", "x"]
    assert scores.left_out == {
        "candy": "no scripted episodes to normalise by",
        "mario": "the scripted mean is -5, not positive",
        "y": "no ok episodes of Tetris",
    }
    assert normalised_scores([r for r in HAND if r["agent"] != "scripted"]).scores == {}


def test_profile_figure_has_labelled_axes_and_n_in_the_legend(tmp_path):
    scores = normalised_scores(HAND)
    fig = profile_figure(scores)
    (ax,) = fig.axes
    assert (ax.get_xlabel(), ax.get_ylabel()) == (X_LABEL, Y_LABEL)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["scripted (n=4)", "x (n=8)", "scripted mean"]
    path = plot_profiles(scores, tmp_path / "profile.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 10_000


def _run_dir(tmp_path, records):
    folder = tmp_path / "run" / "records"
    folder.mkdir(parents=True)
    for record in records:
        (folder / f"{record['episode_id']}.json").write_text(json.dumps(record))
    return tmp_path / "run"


def test_report_aggregate_writes_the_table_and_the_profile(tmp_path, capsys):
    run_dir = _run_dir(tmp_path, HAND)
    assert main(["report", str(run_dir), "--aggregate"]) == 0
    out = capsys.readouterr().out
    assert "**Aggregate over 2048, Tetris: interquartile mean (IQM)" in out
    assert "| x | **125.0 [" in out
    report = run_dir / "report"
    assert (report / "aggregate.md").read_text().count("(n=8)") == 1
    assert (report / "aggregate_profile.png").stat().st_size > 10_000
    assert (report / "aggregate.csv").read_text().splitlines()[2].startswith("x,125,")


def test_report_without_a_baseline_says_why_there_is_no_aggregate(tmp_path):
    run_dir = _run_dir(tmp_path, [r for r in HAND if r["agent"] != "scripted"])
    report = build_report(run_dir, aggregate=True, plots=False)
    assert not report.tables["aggregate"].rows
    assert (
        "> **aggregate not computed**: Left out: 2048: no scripted episodes to normalise by; "
        "tetris: no scripted episodes to normalise by." in report.markdown()
    )


def test_without_rliable_the_aggregate_says_how_to_install_it(tmp_path, monkeypatch, capsys):
    run_dir = _run_dir(tmp_path, HAND)
    monkeypatch.setitem(sys.modules, "rliable", None)  # `import rliable` now fails
    monkeypatch.setitem(sys.modules, "rliable.metrics", None)
    with pytest.raises(MissingStatsExtra, match=r"pip install 'cosplay\[stats\]'"):
        aggregate.require_rliable()
    with pytest.raises(MissingStatsExtra):
        build_report(run_dir, aggregate=True)
    assert not (run_dir / "report").exists()  # refused before anything was written
    assert main(["report", str(run_dir), "--aggregate"]) == 2
    assert "cosplay report: the aggregate view (IQM, performance profiles) needs rliable: " in (
        capsys.readouterr().err
    )
    build_report(run_dir, plots=False)  # the report without --aggregate needs no extra
