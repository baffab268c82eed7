"""The COS-PLAY decision agent inside the harness: suites, CLI flags, usage records, resume.

Everything here runs against the package's fake OpenAI-compatible server (real HTTP on
127.0.0.1, scripted replies), so the whole agent path is exercised in seconds; one slow test
runs the embedded SmolLM2 through the default preset's cosplay row.
"""

import hashlib
import json
import subprocess
import sys

import pytest

from cosplay_agents.cli import main
from cosplay_agents.core.trajectory import read_mcap
from cosplay_agents.decision import factory
from cosplay_agents.decision.factory import make_cosplay_agent
from cosplay_agents.harness.agents import register_agent
from cosplay_agents.harness.run.records import iter_records, record_path
from cosplay_agents.harness.run.runner import run_suite
from cosplay_agents.harness.suite.load import SuiteError, load_suite, parse_suite
from cosplay_agents.llm.fake_server import FakeChatServer

USAGE_KEYS = {"calls", "prompt_tokens", "completion_tokens", "latency_s", "by_adapter", "counts"}


@pytest.fixture(autouse=True)
def _fresh_backends():
    """Each test starts and ends without shared backends (fake servers are closed)."""
    factory.close_shared_backends()
    yield
    factory.close_shared_backends()


def _cosplay_smoke(games=None):
    suite = load_suite("smoke").override(agents=["cosplay"], games=games)
    (entry,) = suite.agents
    assert entry.options["llm"] == "fake" and entry.label == "cosplay (fake LLM)"
    return suite


def _without_clocks(record):
    """A record minus its clock readings (wall time, call latencies)."""
    out = {k: v for k, v in record.items() if k != "wall_seconds"}
    out["usage"] = {
        seat: {k: v for k, v in usage.items() if k not in ("latency_s", "by_adapter")}
        for seat, usage in record.get("usage", {}).items()
    }
    return out


def test_smoke_suite_with_cosplay_on_the_fake_backend(tmp_path):
    suite = _cosplay_smoke()
    summary = run_suite(suite, tmp_path)
    records = list(iter_records(tmp_path))
    assert summary.failed == 0 and summary.ran == len(records) == suite.count() - sum(
        1 for s in suite.episodes() if s.game in summary.skipped_games
    )
    for record in records:
        assert record["status"] == "ok", record.get("error")
        assert record["illegal_actions"] == 0
        usage = record["usage"][record["seat"]]  # only the agent under test has a meter
        assert set(record["usage"]) == {record["seat"]}
        assert set(usage) == USAGE_KEYS
        # intention="reply": one call per decision, each with tokens and a latency
        assert usage["calls"] == record["length"] == usage["counts"]["decisions"]
        assert usage["prompt_tokens"] > 0 and usage["completion_tokens"] > 0
        assert usage["latency_s"] > 0
        assert usage["counts"]["fallbacks"] == 0  # scripted replies parse in every game
        steps = read_mcap(tmp_path / record["trajectory"]).steps
        mine = [s for s in steps if s.agent == record["seat"]]
        assert len(mine) == record["length"]
        for step in mine:
            assert step.extras["agent"] == "cosplay" and step.extras["fallback"] is False
            assert step.extras["prompt"][-1]["role"] == "user" and step.extras["completion"]
            assert "latency_s" not in json.dumps(step.extras)  # clocks stay out of steps
        assert all("usage" not in s.predicates for s in steps)


def test_usage_matches_what_the_server_saw_and_the_backend_is_shared(tmp_path):
    suite = _cosplay_smoke(games=["2048", "candy"])
    run_suite(suite, tmp_path)
    assert len(factory._BACKENDS) == 1  # four episodes, one backend, one fake server
    (backend,) = factory._BACKENDS.values()
    posts = [r for r in backend.server.requests if r["method"] == "POST"]
    records = list(iter_records(tmp_path))
    assert len(records) == 4
    assert sum(r["usage"][r["seat"]]["calls"] for r in records) == len(posts)


def _digest(text):
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def _echo_digest(messages, body):
    """Reply with a digest of the prompt: a reply crossing episodes would not match."""
    return f"ACTION: 1\nINTENTION: [EXECUTE] prompt {_digest(messages[-1]['content'])}"


def test_concurrent_episodes_never_get_each_others_replies(tmp_path):
    def build(game, seed=None, **options):
        backend = {"script": _echo_digest, "latency_s": 0.005}
        return make_cosplay_agent(game, seed, llm="fake", backend_options=backend)

    register_agent("digest-cosplay", build, replace=True)
    suite = parse_suite(
        {
            "name": "c",
            "agents": ["digest-cosplay"],
            "concurrency": 6,
            "games": {"2048": {"episodes": 6, "max_steps": 6}},
        }
    )
    run_suite(suite, tmp_path)
    (backend,) = factory._BACKENDS.values()
    assert backend.server.max_in_flight > 1  # episodes really overlapped on one backend
    checked = 0
    for record in iter_records(tmp_path):
        assert record["status"] == "ok"
        for step in read_mcap(tmp_path / record["trajectory"]).steps:
            prompt = step.extras["prompt"][-1]["content"]
            assert step.extras["completion"].endswith(f"prompt {_digest(prompt)}")
            checked += 1
    assert checked == 36


def test_resumed_run_with_the_cosplay_agent(tmp_path):
    suite = _cosplay_smoke(games=["2048", "avalon"])
    first = run_suite(suite, tmp_path)
    assert (first.ran, first.resumed) == (4, 0)
    before = {r["episode_id"]: r for r in iter_records(tmp_path)}
    lost = "smoke--cosplay_fake_LLM_--avalon--player_1--s0"
    assert lost in before
    record_path(tmp_path, lost).unlink()  # as if the run had been killed with it in flight
    again = run_suite(suite, tmp_path)
    assert (again.ran, again.resumed) == (1, 3)
    after = {r["episode_id"]: r for r in iter_records(tmp_path)}
    assert after.keys() == before.keys()
    assert _without_clocks(after[lost]) == _without_clocks(before[lost])  # same replies
    assert run_suite(suite, tmp_path).ran == 0
    # another backend changes the fingerprint: those records are stale and rerun
    changed = suite.override(agent_options={"cosplay": {"llm": "fake:other-model"}})
    rerun = run_suite(changed, tmp_path)
    assert (rerun.ran, rerun.stale) == (4, 4)


def test_cli_llm_flags_select_a_real_http_server(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("TEST_COSPLAY_KEY", "sk-test-secret")
    with FakeChatServer("ACTION: 2", models=["served-model"], api_key="sk-test-secret") as srv:
        rc = main(["bench", "--suite", "smoke", "--agents", "cosplay,random", "--games", "2048",
                   "--llm", "openai:served-model", "--base-url", srv.base_url,
                   "--api-key-env", "TEST_COSPLAY_KEY", "--run-dir", str(tmp_path), "--quiet",
                   "--no-plots", "--no-trajectories"])  # fmt: skip
        posts = [r for r in srv.requests if r["method"] == "POST"]
    probe, *served = posts  # the preflight's probe comes before any episode
    assert probe["body"]["messages"][0]["content"].startswith("cosplay preflight")
    assert rc == 0
    out, err = capsys.readouterr()
    assert "| cosplay (openai:served-model) | " in out  # the row names the real backend
    assert "preflight: openai:served-model at " in err
    records = [r for r in iter_records(tmp_path) if r["agent_name"] == "cosplay"]
    assert len(records) == 2
    assert sum(r["usage"]["player"]["calls"] for r in records) == len(served) == 40
    assert sum(r["llm"]["openai:served-model"]["requests"] for r in records) == 40
    for record in records:
        assert record["agent_options"]["llm"] == "openai:served-model"
        assert record["agent_options"]["api_key_env"] == "TEST_COSPLAY_KEY"
    text = "".join(p.read_text() for p in (tmp_path / "records").iterdir())
    assert "sk-test-secret" not in text  # the key itself is never written


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--llm", "gpt4"], "--llm: unknown backend spec 'gpt4'; accepted forms: smollm2,"),
        (["--llm", "local:/no/such/folder"], "--llm: no model folder at '/no/such/folder'"),
        (["--base-url", "http://127.0.0.1:1/v1"], "--base-url: applies to llm = 'openai:MODEL'"),
        (["--llm", "openai:m", "--base-url", "localhost:8000"], "--base-url: must be an http(s)"),
        (["--llm", "openai:m", "--api-key-env", "COSPLAY_TEST_UNSET_VAR"],
         "--api-key-env: environment variable COSPLAY_TEST_UNSET_VAR is not set"),
    ],
)  # fmt: skip
def test_cli_bad_llm_flags_exit_2_naming_the_flag(tmp_path, capsys, argv, message):
    rc = main(["bench", "--suite", "smoke", "--agents", "cosplay", "--run-dir", str(tmp_path)]
              + argv)  # fmt: skip
    assert rc == 2
    assert capsys.readouterr().err.startswith(f"cosplay bench: {message}")
    assert not (tmp_path / "records").exists()


def test_cli_llm_flag_needs_a_cosplay_agent(tmp_path, capsys):
    rc = main(["bench", "--suite", "smoke", "--agents", "random", "--llm", "fake",
               "--run-dir", str(tmp_path)])  # fmt: skip
    assert rc == 2
    err = capsys.readouterr().err
    assert err.startswith("cosplay bench: --llm: no 'cosplay' agent in the suite")


def _agent(**options):
    return {"name": "cosplay", "options": {"llm": "fake", **options}}


@pytest.mark.parametrize(
    ("agent", "key"),
    [
        ({**_agent(), "max_steps": 0}, "agents[1].max_steps"),
        ({**_agent(), "max_steps": "10"}, "agents[1].max_steps"),
        (_agent(llm="gpt4"), "agents[1].options.llm"),
        (_agent(api_key="k"), "agents[1].options.api_key"),
        (_agent(temprature=0), "agents[1].options.temprature"),
        (_agent(skills="all"), "agents[1].options.skills"),
        (_agent(switch={"patience": 2}), "agents[1].options.switch.patience"),
        (_agent(top_k=-1), "agents[1].options.top_k"),
        (_agent(backend_options={"scrpt": "x"}), "agents[1].options.backend_options.scrpt"),
        (_agent(backend_options=[1]), "agents[1].options.backend_options"),
        (
            {"name": "cosplay", "options": {"backend_options": {"script": "x"}}},
            "agents[1].options.backend_options.script",
        ),  # a fake-server option, not smollm2's
    ],
)
def test_bad_cosplay_entries_name_the_key(agent, key):
    with pytest.raises(SuiteError) as info:
        parse_suite({"name": "t", "agents": ["random", agent], "games": {"2048": {}}})
    assert str(info.value).startswith(f"{key}:"), str(info.value)


def test_agent_budget_caps_steps_and_is_labelled():
    suite = parse_suite(
        {
            "name": "t",
            "agents": [
                "random",
                {"name": "cosplay", "episodes": 1, "max_steps": 7, "options": {"llm": "fake"}},
                {"name": "cosplay", "label": "long", "max_steps": 5000, "options": {"llm": "fake"}},
            ],
            "games": {
                "2048": {"episodes": 3},
                "tetris": {"episodes": 2, "max_steps": 4},
                "avalon": {"episodes": 1, "seats": ["player_0"]},
            },
        }
    )
    caps = {}
    for spec in suite.episodes():
        caps.setdefault((spec.agent, spec.game), set()).add(spec.max_steps)
    reduced = "cosplay (reduced: 1 episode, 7 steps)"
    assert [a.label for a in suite.agents] == ["random", reduced, "long"]
    assert caps == {
        ("random", "2048"): {None},  # the env's own cap (200)
        ("random", "tetris"): {4},
        ("random", "avalon"): {None},
        (reduced, "2048"): {7},
        (reduced, "tetris"): {4},  # a budget never lengthens a game
        (reduced, "avalon"): {7},  # the harness decision cap of the whole game
        ("long", "2048"): {200},  # capped by the env's step cap, not lengthened
        ("long", "tetris"): {4},
        ("long", "avalon"): {5000},
    }
    assert sum(1 for s in suite.episodes() if s.agent == reduced) == 3


def test_default_preset_has_full_budget_base_and_trained_rows_on_tetris():
    suite = load_suite("default")
    base, trained = [a for a in suite.agents if a.name == "cosplay"]
    assert base.options["llm"] == "smollm2" and base.options["decide"] == "option"
    assert base.options["readout"] == "line"  # the trained agent's readout: the same rule
    assert trained.options["checkpoint"] == "tetris"
    baseline = [s for s in suite.episodes() if s.agent_name == "random" and s.game == "tetris"]
    for entry in (base, trained):
        specs = [s for s in suite.episodes() if s.agent == entry.label]
        # the baselines' seeds and cap: its row is comparable with theirs
        assert [(s.game, s.seed, s.max_steps) for s in specs] == [
            (s.game, s.seed, s.max_steps) for s in baseline
        ]
        assert len(specs) == 8 and specs[0].max_steps is None  # the env's own cap: 200
    # --agents cosplay keeps the preset's first entry (label, budget, options)
    assert suite.override(agents=["cosplay"]).agents == (base,)


def test_unavailable_agent_is_skipped_loudly(tmp_path):
    register_agent(
        "needs-extra",
        lambda game, seed=None, **kw: None,
        replace=True,
        available=lambda options: "needs the 'imaginary' extra",
    )
    suite = parse_suite(
        {"name": "u", "agents": ["random", "needs-extra"], "games": {"2048": {"max_steps": 3}}}
    )
    notes = []
    summary = run_suite(suite, tmp_path, notify=notes.append)
    assert summary.skipped_agents == {"needs-extra": "needs the 'imaginary' extra"}
    assert notes == ["SKIPPED agent needs-extra: needs the 'imaginary' extra"]
    skipped = json.loads((tmp_path / "skipped.json").read_text())
    assert skipped == {"agent needs-extra": "needs the 'imaginary' extra"}
    assert [r["agent"] for r in iter_records(tmp_path)] == ["random"]


def test_loading_suites_with_cosplay_imports_no_torch():
    code = (
        "import sys\n"
        "from cosplay_agents.harness.suite.load import load_suite\n"
        "from cosplay_agents.harness.agents import agent_availability\n"
        "s = load_suite('default')\n"
        "print(s.count(), agent_availability('cosplay', {'llm': 'smollm2'}))\n"
        "print('torch' in sys.modules, 'transformers' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    count, _, flags = out.stdout.strip().partition("\n")
    assert flags == "False False", out.stdout
    assert int(count.split()[0]) == load_suite("default").count()


@pytest.mark.slow
def test_default_cosplay_row_runs_the_embedded_model_once(tmp_path):
    pytest.importorskip("torch")  # the local extra; CI installs it
    suite = load_suite("default").override(
        agents=["cosplay"], games=["tetris"], seeds=[0, 1], max_steps=1, concurrency=2
    )
    summary = run_suite(suite, tmp_path)
    assert summary.failed == 0 and summary.ran == 2
    assert len(factory._BACKENDS) == 1  # one model in the process, shared by both episodes
    for record in iter_records(tmp_path):
        assert record["status"] == "ok" and record["length"] == 1
        assert record["illegal_actions"] == 0
        usage = record["usage"]["player"]
        assert usage["calls"] == 1 and usage["prompt_tokens"] > 100
        (step,) = read_mcap(tmp_path / record["trajectory"]).steps
        assert step.extras["parse"] == "option" and not step.extras["fallback"]


@pytest.mark.slow
def test_the_packaged_tetris_checkpoint_plays_through_cosplay_bench(tmp_path):
    """The documented command, cut to one short episode: the trained adapter is what plays."""
    pytest.importorskip("torch")  # the local extra; CI installs it
    from cosplay_agents.cli import main

    run = tmp_path / "run"
    argv = ["bench", "--agents", "cosplay", "--llm", "smollm2", "--checkpoint", "tetris",
            "--games", "tetris", "--episodes", "1", "--max-steps", "3", "--run-dir", str(run),
            "--quiet", "--no-plots"]  # fmt: skip
    assert main(argv) == 0
    (record,) = iter_records(run)
    assert record["status"] == "ok" and record["length"] == 3
    assert record["agent_options"]["checkpoint"] == "tetris"
    usage = record["usage"]["player"]
    assert list(usage["by_adapter"]) == ["action_taking"] and usage["calls"] == 3
    assert usage["counts"]["fallbacks"] == 0
