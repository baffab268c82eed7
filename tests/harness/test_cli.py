import io
import subprocess
import sys

import gymnasium as gym
import pytest

import cosplay_envs  # noqa: F401
from cosplay_agents.cli import _bench_suite, build_parser, main
from cosplay_agents.harness import SuiteError
from cosplay_agents.harness.games import availability, game_spec
from cosplay_agents.harness.interactive import help_text, play
from cosplay_agents.harness.run.progress import NullProgress, RichProgress, make_progress
from cosplay_agents.harness.run.records import iter_records


def test_play_2048_prints_exactly_the_agent_text():
    moves = ["left", "up", "3", "right", "nonsense", "down"]
    # What an agent would see: the same seed and the accepted moves (nonsense is re-asked).
    env = gym.make("cosplay/2048-v0")
    obs, info = env.reset(seed=4)
    expected = [obs["text"]]
    for move in ["left", "up", 3, "right", "down"]:
        if isinstance(move, str):
            legal = [i for i, m in enumerate(obs["action_mask"]) if m]
            move = legal[[v.lower() for v in info["valid_actions"]].index(move)]
        obs, _, term, trunc, info = env.step(move)
        expected.append(obs["text"])
    out, err = io.StringIO(), io.StringIO()
    rc = play(game_spec("2048"), seed=4, inp=io.StringIO("\n".join(moves) + "\n"), out=out, err=err)
    assert rc == 0
    assert out.getvalue() == "".join(t + "\n" for t in expected)
    assert "not an action id or legal action name: 'nonsense'" in err.getvalue()


def test_play_avalon_via_console_script():
    proc = subprocess.run(
        [sys.executable, "-m", "cosplay_agents.cli", "play", "avalon", "--seed", "1"],
        input="pass\nquit\n", capture_output=True, text=True, check=True,
    )  # fmt: skip
    assert proc.stdout.startswith("Avalon, 5 players. You are player_0.")
    assert "bye" in proc.stderr


def test_bench_report_replay(tmp_path, capsys):
    run = tmp_path / "run"
    rc = main(["bench", "--suite", "smoke", "--games", "2048,candy", "--agents", "random",
               "--run-dir", str(run), "--quiet"])  # fmt: skip
    out = capsys.readouterr().out
    assert rc == 0
    assert "| random | " in out and "2048 Reward" in out
    assert {p.name for p in (run / "report").iterdir()} >= {
        "main.md",
        "main.csv",
        "main.tex",
        "main.png",
    }
    assert len(list(iter_records(run))) == 4
    assert main(["report", str(run), "--format", "csv", "--no-plots"]) == 0
    assert capsys.readouterr().out.startswith("model,2048 Reward mean")
    episode = "smoke--random--2048--player--s0"
    assert main(["replay", str(run), "--episode", episode]) == 0
    text = capsys.readouterr().out
    assert text.startswith(f"episode {episode}  game 2048  seed 0")
    assert text.count(">>> action: ") == 20 and "status ok" in text


def test_bench_bad_suite_exits_2_naming_key(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('agents = ["random"]\n[games.tetris]\nepisodez = 1\n')
    assert main(["bench", "--suite", str(bad), "--run-dir", str(tmp_path / "r")]) == 2
    assert "games.tetris.episodez: unknown key" in capsys.readouterr().err


def test_bad_seed_list_is_a_usage_error_naming_the_syntax(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["bench", "--suite", "smoke", "--seeds", "5-2"])
    assert exit_info.value.code == 2
    assert "bad seed range '5-2'" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("game", "env_id"),
    [("tetris", "cosplay/Tetris-v0"), ("candy", "cosplay/Candy-v0"),
     ("mario", "cosplay/SuperMario-v0")],
)  # fmt: skip
def test_play_single_player_games_show_the_agent_text(game, env_id):
    spec = game_spec(game)
    if game == "mario" and sys.version_info < (3, 13):
        pytest.skip("the mario extra needs Python >= 3.13")  # elsewhere a missing extra fails
    env = gym.make(env_id)
    first = env.reset(seed=2)[0]["text"]
    env.close()
    out, err = io.StringIO(), io.StringIO()
    assert play(spec, seed=2, inp=io.StringIO("bogus\nquit\n"), out=out, err=err) == 0
    assert out.getvalue() == first + "\n"
    assert "not an action id or legal action name: 'bogus'" in err.getvalue()


def test_play_diplomacy_with_bots_in_the_other_seats():
    spec = game_spec("diplomacy")
    assert availability(spec) is None, availability(spec)  # CI installs the extra
    out, err = io.StringIO(), io.StringIO()
    rc = play(spec, seed=0, seat="france", inp=io.StringIO("PASS\nquit\n"), out=out, err=err)
    assert rc == 0
    views = out.getvalue()
    assert views.count("NOW: ") == 2  # the talks, then (after PASS) the orders
    assert "F BRE" in views and err.getvalue().endswith("bye\n")


def test_progress_bar_quiet_when_not_a_tty(monkeypatch):
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False, raising=False)
    assert isinstance(make_progress(), NullProgress)
    assert isinstance(make_progress(quiet=True), NullProgress)
    assert isinstance(make_progress(quiet=False), RichProgress)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["bench", "--suite", "smoke", "--opponent-llm", "openai:m"],
         "cosplay bench: --opponent-llm: agent 'random' takes no options; these flags need an "
         "LLM opponent, e.g. --opponents cosplay\n"),
        (["bench", "--suite", "smoke", "--opponents", "cosplay", "--opponent-base-url", "x"],
         "cosplay bench: --opponent-base-url: must be an http(s) URL, got 'x'\n"),
        (["bench", "--suite", "smoke", "--games", "2048", "--opponent-llm", "openai:m"],
         "cosplay bench: --opponent-llm: the suite has no multi-player game (avalon, diplomacy) "
         "to seat them\n"),
        (["play", "avalon", "--opponent-llm", "openai:m"],
         "cosplay play: --opponent-llm: agent 'scripted' takes no options; these flags need an "
         "LLM opponent, e.g. --opponents cosplay\n"),
        (["play", "avalon", "--opponents", "cosplay", "--opponent-llm", "gpt4"],
         "cosplay play: --opponent-llm: unknown backend spec 'gpt4'; accepted forms: "),
    ],
)  # fmt: skip
def test_opponent_flags_an_opponent_cannot_take_exit_2(tmp_path, capsys, argv, message):
    assert main([*argv, *(["--run-dir", str(tmp_path)] if argv[0] == "bench" else [])]) == 2
    assert capsys.readouterr().err.startswith(message)
    assert not (tmp_path / "records").exists()


def test_version_prints_the_installed_distribution_version(capsys):
    from importlib.metadata import version

    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out == f"cosplay {version('cosplay')}\n"


def test_play_help_lists_legal_actions_and_q_quits_with_status_0():
    # Seed 4's first 2048 board allows up (0), down (2) and left (3); help goes to err, so
    # out is still exactly the one board the agent would have seen.
    env = gym.make("cosplay/2048-v0")
    first = env.reset(seed=4)[0]["text"]
    env.close()
    out, err = io.StringIO(), io.StringIO()
    rc = play(game_spec("2048"), seed=4, inp=io.StringIO("help\nq\n"), out=out, err=err)
    assert rc == 0
    assert out.getvalue() == first + "\n"
    prompt = "action (name or id)> "
    assert err.getvalue() == (
        prompt + "legal actions (name or id):\n  0 up\n  2 down\n  3 left\n"
        "commands: help (this list), q / quit / exit / :q (stop here)\n" + prompt + "bye\n"
    )


def test_help_text_of_a_text_game_lists_moves_then_templates():
    info = {"valid_actions": ["pass", "say I trust player 1."], "action_templates": ["say <m>"]}
    assert help_text({"text": "..."}, info) == (
        "legal actions:\n  pass\n  say I trust player 1.\n  say <m>\n"
        "commands: help (this list), q / quit / exit / :q (stop here)\n"
    )


def test_play_avalon_help_then_q():
    out, err = io.StringIO(), io.StringIO()
    rc = play(game_spec("avalon"), seed=1, inp=io.StringIO("help\nq\n"), out=out, err=err)
    assert rc == 0
    assert out.getvalue().count("Avalon, 5 players. You are player_0.") == 1
    assert err.getvalue().startswith("player_0> legal actions:\n  pass\n")
    assert err.getvalue().endswith("  say <message>\n" + "commands: help (this list), q / quit "
                                   "/ exit / :q (stop here)\nplayer_0> bye\n")  # fmt: skip


URL = "http://127.0.0.1:1/v1"  # never reached: the suite is only built, not run


@pytest.mark.parametrize(
    ("argv", "labels"),
    [
        (["--suite", "default", "--llm", "local:/m"],  # two rows would merge: labels kept, tagged
         ["random", "scripted", "cosplay-smollm2 (base, options) [local:/m]",
          "cosplay-smollm2 (trained: checkpoint tetris) [local:/m]"]),
        (["--suite", "default", "--llm", "smollm2"],  # its own backend: the preset's labels
         ["random", "scripted", "cosplay-smollm2 (base, options)",
          "cosplay-smollm2 (trained: checkpoint tetris)"]),
        (["--suite", "smoke", "--llm", "openai:m", "--base-url", URL],
         ["random", "scripted", "cosplay (openai:m)"]),
        (["--suite", "smoke", "--llm", "smollm2"], ["random", "scripted", "cosplay (smollm2)"]),
        (["--suite", "smoke", "--llm", "fake"], ["random", "scripted", "cosplay (fake LLM)"]),
        (["--suite", "paper", "--agents", "random,cosplay", "--llm", "openai:m",
          "--base-url", URL], ["random", "cosplay (openai:m)"]),
        (["--suite", "paper", "--agents", "random,cosplay", "--llm", "smollm2"],
         ["random", "cosplay"]),
        (["--suite", "smoke", "--agents", "cosplay,random"],  # no --llm: no row moves
         ["cosplay (fake LLM)", "random"]),
    ],
)  # fmt: skip
def test_bench_llm_relabels_the_rows_it_moves(argv, labels, monkeypatch):
    monkeypatch.setattr("os.path.isdir", lambda path: True)  # local:/m is only named, not loaded
    suite = _bench_suite(build_parser().parse_args(["bench", *argv]))
    assert [a.label for a in suite.agents] == labels


def test_the_default_suites_option_row_refuses_a_server_naming_why():
    argv = ["bench", "--suite", "default", "--llm", "openai:m", "--base-url", URL]
    with pytest.raises(SuiteError, match="decide: 'option' reads the model's next-token"):
        _bench_suite(build_parser().parse_args(argv))


def test_bench_llm_keeps_row_labels_apart_when_renaming_would_merge_them(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(
        'name = "t"\n[games.2048]\n'
        '[[agents]]\nname = "cosplay"\nlabel = "a"\noptions = { llm = "fake" }\n'
        '[[agents]]\nname = "cosplay"\nlabel = "b"\noptions = { llm = "fake" }\n'
        '[[agents]]\nname = "cosplay"\nlabel = "c"\nepisodes = 2\noptions = { llm = "fake" }\n'
        '[[agents]]\nname = "cosplay"\nmax_steps = 5\noptions = { llm = "fake:m" }\n'
        '[[agents]]\nname = "random"\n'
    )
    # a and b would both become "cosplay (fake:m)": every renamed row keeps its own label,
    # tagged with the backend; the row already on fake:m is not renamed
    suite = _bench_suite(
        build_parser().parse_args(["bench", "--suite", str(path), "--llm", "fake:m"])
    )
    assert [a.label for a in suite.agents] == [
        "a [fake:m]",
        "b [fake:m]",
        "c [fake:m]",
        "cosplay (reduced: 5 steps)",
        "random",
    ]
