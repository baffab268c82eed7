"""The preflight, the CLI flags that configure the HTTP transport, and what records count.

Everything runs against the fake server on 127.0.0.1 under its server profiles; an
unreachable server is a port nothing listens on.
"""

import socket

import pytest

from cosplay_agents.cli import main
from cosplay_agents.core.loops import run_owning_loop
from cosplay_agents.decision import factory
from cosplay_agents.decision.factory import preflight_cosplay
from cosplay_agents.harness.run.records import iter_records
from cosplay_agents.harness.suite.load import load_suite, parse_suite
from cosplay_agents.llm import PROFILES, FakeChatServer, OpenAIBackend, PreflightError, apreflight


@pytest.fixture(autouse=True)
def _fresh_backends():
    factory.close_shared_backends()
    yield
    factory.close_shared_backends()


def _closed_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _bench(tmp_path, *flags):
    return main(["bench", "--suite", "smoke", "--agents", "cosplay", "--games", "2048",
                 "--run-dir", str(tmp_path), "--quiet", "--no-plots", "--no-trajectories",
                 *flags])  # fmt: skip


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_preflight_learns_what_the_server_honours(name):
    with FakeChatServer("yes", models=["m", "action_taking"], profile=name) as s:
        backend = OpenAIBackend("m", base_url=s.base_url)
        report = run_owning_loop(apreflight(backend, adapters=["action_taking", "ghost"]))
        honoured = "json_schema" in PROFILES[name].honours
        assert report.constraint == ("json_schema" if honoured else "parsed")
        assert backend.capabilities["json_schema"] is honoured
        pinned = PROFILES[name].pinned
        assert report.served == (("m",) if pinned else ("m", "action_taking"))
        assert report.missing == (("action_taking", "ghost") if pinned else ("ghost",))
        assert report.summary().startswith(f"openai:m at {s.base_url}: model served; choices ")
        backend.close()


def test_preflight_errors_name_the_server_and_the_cause():
    port = _closed_port()
    down = OpenAIBackend("m", base_url=f"http://127.0.0.1:{port}/v1", max_retries=1,
                         backoff_base=0.01)  # fmt: skip
    with pytest.raises(PreflightError, match=r"cannot list the served models.*2 attempts.*connect"):
        run_owning_loop(apreflight(down))
    with FakeChatServer("yes", models=["m"], profile="transformers") as s:
        ghost = OpenAIBackend("ghost", base_url=s.base_url)
        with pytest.raises(PreflightError, match=r"model 'ghost' is not served \(m is\).*pinned"):
            run_owning_loop(apreflight(ghost))
        options = {"llm": "openai:m", "base_url": s.base_url, "use_adapters": True}
        with pytest.raises(PreflightError, match="adapter.*skill_retrieval.*not served"):
            run_owning_loop(preflight_cosplay(options))
    assert run_owning_loop(preflight_cosplay({"llm": "fake"})) is None  # nothing to check


def test_an_unreachable_server_is_one_error_before_any_episode(tmp_path, capsys):
    url = f"http://127.0.0.1:{_closed_port()}/v1"
    rc = _bench(tmp_path, "--llm", "openai:m", "--base-url", url, "--llm-retries", "0")
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith(f"cosplay bench: openai:m at {url}: cannot list the served models")
    assert err.count("\n") == 1 and not (tmp_path / "records").exists()


def test_openai_without_a_url_fails_at_load(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("COSPLAY_LLM_BASE_URL", raising=False)
    assert _bench(tmp_path, "--llm", "openai:m") == 2
    message = "cosplay bench: --llm: 'openai:m' needs the server's URL: base_url (--base-url URL"
    assert capsys.readouterr().err.startswith(message)
    with pytest.raises(PreflightError, match="openai:m: no base URL given"):
        run_owning_loop(preflight_cosplay({"llm": "openai:m"}))  # options not checked first


def test_a_model_the_server_does_not_serve_is_one_error(tmp_path, capsys):
    with FakeChatServer("x", models=["served"], profile="vllm") as s:
        rc = _bench(tmp_path, "--llm", "openai:other", "--base-url", s.base_url)
        gets = [r for r in s.requests if r["method"] == "GET"]
    assert rc == 2 and len(gets) == 1
    assert "model 'other' is not served (served is)" in capsys.readouterr().err
    assert not (tmp_path / "records").exists()


def test_a_run_on_a_server_that_ignores_the_schema(tmp_path, capsys):
    script = "INTENTION: [MERGE] keep merging\nACTION: 2"
    with FakeChatServer(script, models=["m"], profile="transformers") as s:
        rc = _bench(tmp_path, "--llm", "openai:m", "--base-url", s.base_url,
                    "--llm-timeout", "7.5", "--llm-retries", "1")  # fmt: skip
    assert rc == 0
    out, err = capsys.readouterr()
    assert "| cosplay (openai:m) | " in out
    assert "preflight: openai:m at " in err and "choices parsed" in err
    records = list(iter_records(tmp_path))
    assert len(records) == 2
    for record in records:
        assert record["agent_options"]["llm_timeout"] == 7.5
        assert record["agent_options"]["llm_retries"] == 1
        llm = record["llm"]["openai:m"]
        decisions = record["usage"]["player"]["counts"]["decisions"]
        # the preflight learned the schema is ignored: every episode request went plain
        assert llm["calls"] == llm["requests"] == llm["parsed"] == decisions
        assert llm["constraint"] == {} and llm["faults"] == {}
        assert llm["fallbacks"] == 0  # "ACTION: 2" read by the agent's own parser


def test_timeout_and_retries_reach_the_backend(tmp_path, capsys):
    suite = parse_suite({
        "name": "t", "agents": [{"name": "cosplay", "options": {
            "llm": "openai:m", "base_url": "http://127.0.0.1:9/v1", "llm_timeout": 3,
            "llm_retries": 0}}],
        "games": {"2048": {"episodes": 1}},
    })  # fmt: skip
    (entry,) = suite.agents
    agent = factory.make_cosplay_agent("2048", 0, **entry.options)
    assert agent.backend.max_retries == 0
    assert agent.backend._sdk_args["timeout"].read == 3.0
    for flag, value, message in [
        ("--llm-timeout", "0", "--llm-timeout: must be a number of seconds > 0, got 0.0"),
        ("--llm-retries", "-1", "--llm-retries: must be an integer >= 0, got -1"),
    ]:
        rc = _bench(tmp_path, "--llm", "openai:m", "--base-url", "http://127.0.0.1:9/v1",
                    flag, value)  # fmt: skip
        assert rc == 2 and capsys.readouterr().err.startswith(f"cosplay bench: {message}")
    rc = _bench(tmp_path, "--llm", "smollm2", "--llm-timeout", "5")
    assert rc == 2
    assert "--llm-timeout: applies to HTTP backends" in capsys.readouterr().err


def test_generic_http_settings_survive_llm_and_specific_ones_do_not():
    suite = parse_suite({
        "name": "g", "agents": [{"name": "cosplay", "label": "c", "options": {
            "llm": "fake", "llm_timeout": 9, "backend_options": {
                "script": "ACTION: 1", "profile": "vllm", "timeout": 5, "max_retries": 1,
                "headers": {"X-Run": "g"}, "max_concurrency": 2}}}],
        "games": {"2048": {"episodes": 1}},
    })  # fmt: skip
    extra = {"llm": "openai:m", "base_url": "http://127.0.0.1:9/v1"}
    moved = suite.override(agent_options={"cosplay": extra}).agents[0].options
    assert moved == {
        **extra,
        "llm_timeout": 9,
        "backend_options": {"timeout": 5, "max_retries": 1, "headers": {"X-Run": "g"},
                            "max_concurrency": 2},
    }  # fmt: skip
    local = suite.override(agent_options={"cosplay": {"llm": "smollm2"}}).agents[0].options
    assert local == {"llm": "smollm2"}  # an in-process model has no timeout or retries


def test_smoke_label_unchanged_without_llm():
    (entry,) = load_suite("smoke").override(agents=["cosplay"]).agents
    assert entry.label == "cosplay (fake LLM)"


def test_an_unreachable_opponent_server_is_one_error_too(tmp_path, capsys):
    url = f"http://127.0.0.1:{_closed_port()}/v1"
    rc = main(["bench", "--suite", "smoke", "--agents", "scripted", "--games", "avalon",
               "--opponents", "cosplay", "--opponent-llm", "openai:opp", "--opponent-base-url",
               url, "--opponent-llm-retries", "0", "--opponent-llm-timeout", "2",
               "--run-dir", str(tmp_path), "--quiet", "--no-plots"])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith(f"cosplay bench: openai:opp at {url}: cannot list")
    assert "gave up after 1 attempt; last: cannot connect" in err
    assert not (tmp_path / "records").exists()
