"""The OpenAI-compatible backend against the fake server, under every server profile.

Real sockets, the real ``openai`` SDK, no mocks: each test runs against every profile of
:mod:`cosplay_agents.llm.fake_profiles` (an ideal server, vLLM-, transformers-serve- and
Ollama-like ones), and asserts what the client must do on each: the same texts whether the
server honours ``n`` or not, retries that are counted, errors named by their cause.
"""

import asyncio
import json
import threading
import time

import pytest

from cosplay_agents.core.loops import run_owning_loop
from cosplay_agents.llm import (
    PROFILES,
    AuthenticationError,
    BackendError,
    BackendTimeout,
    FakeChatServer,
    ModelNotFoundError,
    OpenAIBackend,
)

MSG = [{"role": "user", "content": "which way"}]
FAST = {"backoff_base": 0.01, "backoff_max": 0.05}
REPLIES = ["one", "two two", "three three three"]


@pytest.fixture(params=sorted(PROFILES))
def profile(request):
    return PROFILES[request.param]


@pytest.fixture
def server(profile):
    with FakeChatServer(REPLIES, models=["m", "skill"], profile=profile) as s:
        yield s


def client(server, **kw):
    return OpenAIBackend("m", base_url=server.base_url, **{**FAST, **kw})


def posts(server):
    return [r["body"] for r in server.requests if r["method"] == "POST"]


def test_n_samples_native_or_emulated_with_usage_as_reported(server, profile):
    with client(server) as backend:
        result = backend.chat(MSG, n=3, temperature=0.7, top_p=0.9, max_tokens=5, seed=4)
        assert result.texts == REPLIES  # the same three samples either way
        assert result.finish_reasons == ["stop"] * 3
        bodies = posts(server)
        if profile.n:
            assert [b["n"] for b in bodies] == [3]
            assert backend.stats.snapshot()["n"] == {"native": 1}
        else:  # the server ignored n: the other two samples came one request each
            assert [b.get("n") for b in bodies] == [3, None, None]
            assert [b["seed"] for b in bodies] == [4, 5, 6]
            assert backend.stats.snapshot()["n"] == {"emulated": 1}
            assert backend.capabilities["n"] is False
        assert bodies[0] == {"model": "m", "messages": MSG, "n": 3, "temperature": 0.7,
                             "top_p": 0.9, "max_tokens": 5, "seed": 4}  # fmt: skip
        prompt = profile.prompt_tokens(MSG) * len(bodies)
        written = sum(profile.count(t) for t in REPLIES)
        assert (result.usage.prompt_tokens, result.usage.completion_tokens) == (prompt, written)
        drained = backend.meter.drain()
        assert drained["calls"] == 1 and drained["completion_tokens"] == written
        assert backend.stats.snapshot()["requests"] == len(bodies)


def test_adapter_is_the_model_field_and_a_pinned_server_says_so(server, profile):
    with client(server) as backend:
        if profile.pinned:  # transformers serve: HTTP 400 "Server is pinned to 'm'"
            with pytest.raises(ModelNotFoundError, match=r"'skill'.*HTTP 400.*pinned"):
                backend.chat(MSG, adapter="skill")
            assert backend.list_models() == ["m"]
            assert len(posts(server)) == 1  # not retried
            return
        result = backend.chat(MSG, adapter="skill")
        assert posts(server)[-1]["model"] == "skill"
        assert result.model == "skill" and result.adapter == "skill"
        assert backend.meter.drain()["by_adapter"]["skill"]["calls"] == 1
        assert backend.list_models() == ["m", "skill"]
        assert backend.adapters == ("m", "skill")


def test_retries_injected_500s_then_succeeds(server):
    server.fail_next(500, 2)
    with client(server, max_retries=3) as backend:
        assert backend.chat(MSG).text == "one"
        assert len(server.requests) == 3
        assert len(backend.retry_delays) == 2
        # exponential back-off with jitter in [0.5, 1) of the base, per attempt
        assert 0.005 <= backend.retry_delays[0] < 0.01
        assert 0.01 <= backend.retry_delays[1] < 0.02
        stats = backend.stats.snapshot()
        assert (stats["calls"], stats["requests"], stats["retries"]) == (1, 3, 2)
        assert stats["faults"] == {"http_5xx": 2}


def test_gives_up_after_max_retries_with_a_clear_error(server):
    server.fail_next(503, 10)
    with client(server, max_retries=2) as backend:
        with pytest.raises(BackendError, match=r"gave up after 3 attempts; last: HTTP 503"):
            backend.chat(MSG)
        assert backend.stats.snapshot()["faults"] == {"http_5xx": 3}
    assert len(server.requests) == 3


def test_timeouts_are_retried_then_raise_backend_timeout(server):
    server.delay_next(1.0, 1)
    with client(server, timeout=0.2, max_retries=2) as backend:
        assert backend.chat(MSG).text == "one"  # the retry is answered
        server.delay_next(1.0, 3)
        with pytest.raises(BackendTimeout, match="gave up after 3 attempts; last: timed out"):
            backend.chat(MSG)
        assert isinstance(BackendTimeout("x"), TimeoutError)
        assert backend.stats.snapshot()["faults"] == {"timeout": 4}
    assert len(server.requests) == 5  # 1 + 1 retry, then 3 attempts


def test_429_honours_retry_after(server):
    server.fail_next(429, 2, retry_after=0.08)
    with client(server) as backend:
        start = time.perf_counter()
        assert backend.chat(MSG).text == "one"
        assert time.perf_counter() - start >= 0.1
    # Retry-After (0.08) beats the tiny computed waits but stays under backoff_max (0.05 cap)
    assert backend.retry_delays == [0.05, 0.05]


def test_auth_error_is_raised_at_once(profile):
    with FakeChatServer("hi", models=["m"], api_key="right", profile=profile) as s:
        with OpenAIBackend("m", base_url=s.base_url, api_key="wrong", **FAST) as backend:
            with pytest.raises(AuthenticationError, match="HTTP 401"):
                backend.chat(MSG)
        assert len(s.requests) == 1  # no retries, no other provider
        assert s.requests[0]["authorization"] == "Bearer wrong"
        with OpenAIBackend("m", base_url=s.base_url, api_key="right") as backend:
            assert backend.chat(MSG).text == "hi"


def test_unknown_model_is_recognised_from_status_and_body(server, profile):
    with OpenAIBackend("nope", base_url=server.base_url, **FAST) as backend:
        status = profile.missing_model[0]
        with pytest.raises(ModelNotFoundError, match=rf"'nope'.*HTTP {status}"):
            backend.chat(MSG)
        assert backend.stats.snapshot()["faults"] == {"model_not_found": 1}
    assert len(server.requests) == 1


def test_other_4xx_is_not_retried(server):
    server.fail_next(400, 1)
    with client(server) as backend:
        with pytest.raises(BackendError, match="HTTP 400: injected fault 400"):
            backend.chat(MSG)
    assert len(server.requests) == 1


def test_list_models_is_retried_like_a_chat(server, profile):
    server.fail_next(503, 1)
    with client(server) as backend:
        assert backend.list_models() == (["m"] if profile.pinned else ["m", "skill"])
        server.fail_next(429, 1)

        async def listed():
            return await backend.alist_models()

        assert run_owning_loop(listed())[0] == "m"
        stats = backend.stats.snapshot()
        assert (stats["requests"], stats["retries"], stats["calls"]) == (4, 2, 0)


def test_sync_concurrency_limit_measured_at_the_server(profile):
    with FakeChatServer("ok", models=["m"], latency_s=0.08, profile=profile) as s:
        with OpenAIBackend("m", base_url=s.base_url, max_concurrency=2) as backend:
            threads = [threading.Thread(target=backend.chat, args=(MSG,)) for _ in range(8)]
            for t in threads:
                t.start()
            for t in threads:
                t.join()
        assert len(s.requests) == 8
        assert s.max_in_flight == 2


def test_async_concurrency_limit_and_achat(profile):
    def shout(messages, body):
        return messages[-1]["content"].upper()

    with FakeChatServer(shout, models=["m"], latency_s=0.08, profile=profile) as s:
        backend = OpenAIBackend("m", base_url=s.base_url, max_concurrency=3)

        async def run():
            calls = [backend.achat([{"role": "user", "content": f"q{i}"}]) for i in range(9)]
            results = await asyncio.gather(*calls)
            await backend.aclose()
            return [r.text for r in results]

        assert asyncio.run(run()) == [f"Q{i}" for i in range(9)]
        assert s.max_in_flight == 3


def test_a_wide_backend_spreads_its_requests_over_one_client_per_32(server):
    backend = OpenAIBackend("m", base_url=server.base_url, max_concurrency=65)

    async def run():
        replies = await asyncio.gather(*(backend.achat(MSG) for _ in range(6)))
        (state,) = backend._async.values()
        return [r.text for r in replies], state.clients, state.turn

    texts, clients, turns = run_owning_loop(run())
    assert len(texts) == 6 and turns == 6
    assert len(clients) == 3 and all(c.is_closed() for c in clients)
    assert len({id(c) for c in clients}) == 3


def test_loop_clients_take_turns() -> None:
    from cosplay_agents.llm.sdk_clients import LoopClients

    clients = LoopClients(["a", "b", "c"], asyncio.Semaphore(1))  # type: ignore[list-item]
    assert [clients.next_client() for _ in range(7)] == ["a", "b", "c", "a", "b", "c", "a"]


def test_async_retries_and_the_loops_client_is_closed(server):
    server.fail_next(502, 2)
    backend = client(server)

    async def two_calls():
        first = await backend.achat(MSG)
        (state,) = backend._async.values()
        return first.text, (await backend.achat(MSG)).text, state.clients

    first, second, clients = run_owning_loop(two_calls())
    assert (first, second) == ("one", "two two")
    assert len(server.requests) == 4
    assert len(clients) == 1  # max_concurrency 8: one client per 32 requests in flight
    assert all(c.is_closed() for c in clients) and backend._async == {}  # before the loop ended
    backend.close()


def test_streaming_sync_and_async_with_or_without_done(server, profile):
    with client(server) as backend:
        assert list(backend.stream(MSG)) == ["one"]
        assert list(backend.stream(MSG)) == ["two ", "two"]
        body = posts(server)[-1]
        assert body["stream"] is True and body["stream_options"] == {"include_usage": True}
        assert backend.meter.drain()["completion_tokens"] == 3

        async def collect():
            return [p async for p in backend.astream(MSG)]

        assert run_owning_loop(collect()) == ["three ", "three ", "three"]
        assert backend.stats.snapshot()["calls"] == 3
        with pytest.raises(ValueError, match="n=1"):
            list(backend.stream(MSG, n=2))


def test_constrained_choice_json_schema_is_verified(profile):
    choices = ["left", "right", "rotate"]
    with FakeChatServer("right", models=["m"], profile=profile) as s, client(s) as backend:
        first = backend.chat(MSG, choices=choices)
        second = backend.chat(MSG, choices=choices)
        bodies = posts(s)
        schema = bodies[0]["response_format"]["json_schema"]["schema"]
        assert schema["properties"]["choice"]["enum"] == choices
        assert first.choice == second.choice == "right"
        if "json_schema" in profile.honours:
            assert first.constraint == second.constraint == "json_schema"
            assert json.loads(first.text) == {"choice": "right"}
            assert "response_format" in bodies[1]
            assert backend.stats.snapshot()["constraint"] == {
                "json_schema": {"honoured": 2, "not_honoured": 0}
            }
        else:  # 200 with free text: parsed and labelled so, then plain requests
            assert first.constraint == second.constraint == "parsed"
            assert first.text == "right"
            assert "response_format" not in bodies[1]
            assert bodies[1]["messages"][-1]["content"].endswith("verbatim:\nleft\nright\nrotate")
            stats = backend.stats.snapshot()
            assert stats["constraint"] == {"json_schema": {"honoured": 0, "not_honoured": 1}}
            assert stats["parsed"] == 1 and backend.capabilities == {"json_schema": False}
        assert MSG[0]["content"] == "which way"  # the caller's messages are untouched


def test_constrained_choice_guided_choice_mode(profile):
    with FakeChatServer("I pick c", models=["m"], profile=profile) as s:
        backend = OpenAIBackend("m", base_url=s.base_url, structured="guided_choice", **FAST)
        with backend:
            result = backend.chat(MSG, choices=["a b", "c"])
        bodies = posts(s)
        assert bodies[0]["guided_choice"] == ["a b", "c"]
        assert bodies[0]["structured_outputs"] == {"choice": ["a b", "c"]}
        assert "response_format" not in bodies[0]
        if "guided_choice" in profile.honours:  # forced into the set
            assert (result.chosen, result.constraint, len(bodies)) == (["a b"], "guided_choice", 1)
        elif profile.strict_fields:  # 422 "Unexpected fields": learned, resent plain once
            assert (result.chosen, result.constraint, len(bodies)) == (["c"], "parsed", 2)
            assert "guided_choice" not in bodies[1]
            assert backend.stats.snapshot()["faults"] == {"structured_rejected": 1}
        else:  # accepted and ignored: the free reply is parsed
            assert (result.chosen, result.constraint, len(bodies)) == (["c"], "parsed", 1)
        assert backend.capabilities["guided_choice"] is ("guided_choice" in profile.honours)
