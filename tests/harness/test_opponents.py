"""Opponents as first-class agents: their options reach their backend, records name them.

Every episode here is a real Avalon game whose other seats are the decision agent on the
package's fake OpenAI-compatible server (real HTTP on 127.0.0.1), so what the server received
shows which model each seat asked for.
"""

import io

import pytest

from cosplay_agents.cli import main
from cosplay_agents.decision import factory
from cosplay_agents.harness.agents import register_agent
from cosplay_agents.harness.games import game_spec
from cosplay_agents.harness.interactive import play
from cosplay_agents.harness.opponents import OpponentSpec, public_options
from cosplay_agents.harness.run.records import iter_records
from cosplay_agents.harness.run.runner import run_suite
from cosplay_agents.harness.suite.load import parse_suite
from cosplay_agents.llm.fake_server import FakeChatServer

SEATS = [f"player_{i}" for i in range(5)]
STEPS = 12  # the harness decision cap of each whole Avalon game


@pytest.fixture(autouse=True)
def _fresh_backends():
    """Each test starts and ends without shared backends (fake servers are closed)."""
    factory.close_shared_backends()
    yield
    factory.close_shared_backends()


def _posts(server):
    """The episodes' requests: the preflight's probe, sent once before the run, is not one."""
    posts = [r for r in server.requests if r["method"] == "POST"]
    return [p for p in posts if not _is_probe(p)]


def _is_probe(post):
    return post["body"]["messages"][0]["content"].startswith("cosplay preflight")


def _bench(tmp_path, *flags):
    return main(["bench", "--suite", "smoke", "--games", "avalon", "--max-steps", str(STEPS),
                 "--run-dir", str(tmp_path), "--quiet", "--no-plots", *flags])  # fmt: skip


def test_cli_opponent_flags_reach_the_opponents_backend_and_the_record(tmp_path, capsys):
    # replies that name no action: every opponent decision falls back, and the record says so
    with FakeChatServer("no idea", models=["opp-model"]) as server:
        rc = _bench(tmp_path, "--agents", "scripted", "--opponents", "cosplay", "--opponent-llm",
                    "openai:opp-model", "--opponent-base-url", server.base_url)  # fmt: skip
        posts = _posts(server)
        probes = [r for r in server.requests if r["method"] == "POST" and _is_probe(r)]
    assert rc == 0 and len(probes) == 1  # one preflight for the opponents of both episodes
    records = list(iter_records(tmp_path))
    assert [r["seat"] for r in records] == ["player_0", "player_1"]  # the smoke preset's seats
    assert {p["body"]["model"] for p in posts} == {"opp-model"}
    described = {
        "name": "cosplay",
        "label": "cosplay (openai:opp-model)",
        "options": {"llm": "openai:opp-model", "base_url": server.base_url},
        "model": "openai:opp-model",
    }
    total = 0
    for record in records:
        others = [s for s in SEATS if s != record["seat"]]
        assert record["status"] == "ok" and record["total_steps"] == STEPS
        assert record["opponents"] == dict.fromkeys(others, "cosplay")  # old readers' field
        assert record["opponent_agents"] == {s: described for s in others}
        theirs = STEPS - record["length"]
        assert record["opponent_fallbacks"] == {"fallbacks": theirs, "decisions": theirs}
        assert set(record["usage"]) == set(others)  # the scripted seat under test has no meter
        calls = sum(record["usage"][s]["calls"] for s in others)
        assert calls == theirs  # intention="reply": one call per decision
        total += theirs
    assert len(posts) == total == 2 * STEPS - sum(r["length"] for r in records)
    out = capsys.readouterr().out
    note = f"Opponents: cosplay (openai:opp-model) (fell back in {total} of {total} decisions)."
    assert f"**Per-role win rates for Avalon (%), 95% CI.**\n\n{note}\n\n| Model |" in out


def test_agent_and_opponents_on_two_models_of_one_server(tmp_path):
    with FakeChatServer("no idea", models=["me", "opp"]) as server:
        rc = _bench(tmp_path, "--agents", "cosplay", "--llm", "openai:me",
                    "--base-url", server.base_url, "--opponents", "cosplay", "--opponent-llm",
                    "openai:opp", "--opponent-base-url", server.base_url)  # fmt: skip
        posts = _posts(server)
    assert rc == 0
    by_model = {m: sum(p["body"]["model"] == m for p in posts) for m in ("me", "opp")}
    records = list(iter_records(tmp_path))
    mine = sum(r["usage"][r["seat"]]["calls"] for r in records)
    theirs = sum(r["opponent_fallbacks"]["decisions"] for r in records)
    assert by_model == {"me": mine, "opp": theirs} and len(posts) == mine + theirs
    assert mine == sum(r["length"] for r in records) and mine + theirs == 2 * STEPS
    for record in records:
        assert record["agent_options"]["llm"] == "openai:me"
        assert {a["model"] for a in record["opponent_agents"].values()} == {"openai:opp"}


OPPONENT_TABLE = {
    "name": "cosplay",
    "options": {
        "llm": "fake",
        "constrained": True,
        "backend_options": {"script": "ACTION: 1\nINTENTION: [EXECUTE] follow the plan"},
    },
}


def test_suite_opponent_table_runs_resumes_and_changes_the_fingerprint(tmp_path):
    def suite(opponents):
        return parse_suite(
            {
                "name": "o",
                "agents": ["random"],
                "games": {
                    "avalon": {"seats": ["player_3"], "max_steps": STEPS, "opponents": opponents}
                },
            }
        )

    summary = run_suite(suite(OPPONENT_TABLE), tmp_path)
    assert (summary.ran, summary.failed) == (1, 0)
    (record,) = iter_records(tmp_path)
    (backend,) = factory._BACKENDS.values()  # the backend_options reached the opponents' backend
    assert len(_posts(backend.server)) == STEPS - record["length"]
    theirs = STEPS - record["length"]
    assert record["opponent_fallbacks"] == {"fallbacks": 0, "decisions": theirs}
    assert record["opponent_agents"]["player_0"] == {
        "name": "cosplay",
        "label": "cosplay (fake)",
        "options": OPPONENT_TABLE["options"],
        "model": "fake:fake-model",
    }
    assert run_suite(suite(OPPONENT_TABLE), tmp_path).ran == 0  # same fingerprint: resumed
    relabelled = {**OPPONENT_TABLE, "label": "the bots"}
    assert run_suite(suite(relabelled), tmp_path).ran == 0  # a label is not an episode change
    rerun = run_suite(suite("random"), tmp_path)
    assert (rerun.ran, rerun.stale) == (1, 1)
    (record,) = iter_records(tmp_path)
    assert "opponent_fallbacks" not in record  # baselines count no fallbacks
    assert record["opponent_agents"]["player_0"] == {
        "name": "random",
        "label": "random",
        "options": {},
        "model": None,
    }


def test_an_opponent_that_cannot_run_here_skips_its_game(tmp_path):
    register_agent(
        "opponent-needs-extra",
        lambda game, seed=None, **kw: None,
        replace=True,
        available=lambda options: "needs the 'imaginary' extra",
    )
    suite = parse_suite(
        {
            "name": "u",
            "agents": ["random"],
            "games": {"2048": {"max_steps": 2}, "avalon": {"opponents": "opponent-needs-extra"}},
        }
    )
    notes = []
    summary = run_suite(suite, tmp_path, notify=notes.append)
    reason = "opponent opponent-needs-extra: needs the 'imaginary' extra"
    assert summary.skipped_games == {"avalon": reason}
    assert notes == [f"SKIPPED avalon: {reason}"]
    assert [r["game"] for r in iter_records(tmp_path)] == ["2048"]


def test_play_seats_bots_with_the_opponent_options():
    with FakeChatServer("ACTION: 1", models=["bot-model"]) as server:
        bots = OpponentSpec("cosplay", {"llm": "openai:bot-model", "base_url": server.base_url})
        out, err = io.StringIO(), io.StringIO()
        rc = play(game_spec("avalon"), seed=1, seat="player_2", opponents=bots,
                  inp=io.StringIO("quit\n"), out=out, err=err)  # fmt: skip
        posts = _posts(server)
    assert rc == 0 and out.getvalue().startswith("Avalon, 5 players. You are player_2.")
    assert posts and {p["body"]["model"] for p in posts} == {"bot-model"}


def test_records_never_carry_secret_options():
    options = {
        "llm": "openai:m",
        "api_key_env": "MY_KEY_VAR",
        "api_key": "sk-1",
        "max_tokens": 8,
        "backend_options": {"token": "t", "auth_token": "t", "timeout_s": 3},
    }
    assert public_options(options) == {
        "llm": "openai:m",
        "api_key_env": "MY_KEY_VAR",
        "max_tokens": 8,
        "backend_options": {"timeout_s": 3},
    }
    assert OpponentSpec("x:Y", options).describe()["options"] == public_options(options)
