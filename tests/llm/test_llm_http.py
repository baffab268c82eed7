"""The OpenAI-compatible backend against the package's fake server (real sockets, no mocks)."""

import asyncio
import json
import subprocess
import sys
import threading
import time

import pytest

from cosplay_agents.core.loops import run_owning_loop
from cosplay_agents.llm import (
    AuthenticationError,
    BackendError,
    BackendTimeout,
    FakeChatServer,
    ModelNotFoundError,
    OpenAIBackend,
)

MSG = [{"role": "user", "content": "which way"}]
FAST = {"backoff_base": 0.01, "backoff_max": 0.05}


@pytest.fixture
def server():
    with FakeChatServer(["one", "two two", "three three three"], models=["m", "skill"]) as s:
        yield s


def client(server, **kw):
    return OpenAIBackend("m", base_url=server.base_url, **{**FAST, **kw})


def test_chat_n_samples_usage_and_body(server):
    with client(server) as backend:
        result = backend.chat(
            MSG, n=3, temperature=0.7, top_p=0.9, max_tokens=5, seed=4, stop=["\n"]
        )
        assert result.texts == ["one", "two two", "three three three"]
        assert result.finish_reasons == ["stop"] * 3
        assert (result.usage.prompt_tokens, result.usage.completion_tokens) == (2, 6)
        body = server.requests[-1]["body"]
        assert body == {
            "model": "m",
            "messages": MSG,
            "n": 3,
            "temperature": 0.7,
            "top_p": 0.9,
            "max_tokens": 5,
            "seed": 4,
            "stop": ["\n"],
        }
        drained = backend.meter.drain()
        assert drained["calls"] == 1 and drained["completion_tokens"] == 6


def test_adapter_is_the_model_field(server):
    with client(server) as backend:
        result = backend.chat(MSG, adapter="skill")
        assert server.requests[-1]["body"]["model"] == "skill"
        assert result.model == "skill" and result.adapter == "skill"
        assert backend.meter.drain()["by_adapter"]["skill"]["calls"] == 1
        assert backend.list_models() == ["m", "skill"]


def test_retries_injected_500s_then_succeeds(server):
    server.fail_next(500, 2)
    with client(server, max_retries=3) as backend:
        assert backend.chat(MSG).text == "one"
    assert len(server.requests) == 3
    assert len(backend.retry_delays) == 2
    # exponential back-off with jitter in [0.5, 1) of the base, per attempt
    assert 0.005 <= backend.retry_delays[0] < 0.01
    assert 0.01 <= backend.retry_delays[1] < 0.02


def test_gives_up_after_max_retries_with_a_clear_error(server):
    server.fail_next(503, 10)
    with client(server, max_retries=2) as backend:
        with pytest.raises(BackendError, match=r"gave up after 3 attempts; last: HTTP 503"):
            backend.chat(MSG)
    assert len(server.requests) == 3


def test_timeouts_are_retried_then_raise_backend_timeout(server):
    server.delay_next(1.0, 1)
    with client(server, timeout=0.2, max_retries=2) as backend:
        assert backend.chat(MSG).text == "one"  # the retry is answered
        server.delay_next(1.0, 3)
        with pytest.raises(BackendTimeout, match="gave up after 3 attempts; last: timed out"):
            backend.chat(MSG)
        assert isinstance(BackendTimeout("x"), TimeoutError)
    assert len(server.requests) == 5  # 1 + 1 retry, then 3 attempts


def test_429_honours_retry_after(server):
    server.fail_next(429, 2, retry_after=0.08)
    with client(server) as backend:
        start = time.perf_counter()
        assert backend.chat(MSG).text == "one"
        assert time.perf_counter() - start >= 0.1
    # Retry-After (0.08) beats the tiny computed waits but stays under backoff_max (0.05 cap)
    assert backend.retry_delays == [0.05, 0.05]


def test_jitter_is_seeded_and_reproducible_across_processes(server):
    code = (
        "from cosplay_agents.llm.openai_backend import OpenAIBackend, _Retry\n"
        "b = OpenAIBackend('m', base_url='http://127.0.0.1:9/v1', seed=7)\n"
        "print([round(b._delay(k, _Retry('x')), 9) for k in range(5)])\n"
    )
    runs = [
        subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
        for _ in range(2)
    ]
    here = OpenAIBackend("m", base_url="http://127.0.0.1:9/v1", seed=7)
    from cosplay_agents.llm.openai_backend import _Retry

    local = str([round(here._delay(k, _Retry("x")), 9) for k in range(5)])
    assert runs[0].stdout.strip() == runs[1].stdout.strip() == local
    other = OpenAIBackend("m", base_url="http://127.0.0.1:9/v1", seed=8)
    assert str([round(other._delay(k, _Retry("x")), 9) for k in range(5)]) != local


def test_auth_error_is_raised_at_once():
    with FakeChatServer("hi", models=["m"], api_key="right") as s:
        with OpenAIBackend("m", base_url=s.base_url, api_key="wrong", **FAST) as backend:
            with pytest.raises(AuthenticationError, match="HTTP 401"):
                backend.chat(MSG)
        assert len(s.requests) == 1  # no retries, no other provider
        assert s.requests[0]["authorization"] == "Bearer wrong"
        with OpenAIBackend("m", base_url=s.base_url, api_key="right") as backend:
            assert backend.chat(MSG).text == "hi"


def test_unknown_model_raises_model_not_found(server):
    with OpenAIBackend("nope", base_url=server.base_url, **FAST) as backend:
        with pytest.raises(ModelNotFoundError, match="'nope'.*does not exist"):
            backend.chat(MSG)
        with pytest.raises(ModelNotFoundError, match="'ghost'"):
            backend.chat(MSG, adapter="ghost")
    assert len(server.requests) == 2


def test_other_4xx_is_not_retried(server):
    server.fail_next(400, 1)
    with client(server) as backend:
        with pytest.raises(BackendError, match="HTTP 400"):
            backend.chat(MSG)
    assert len(server.requests) == 1


def test_sync_concurrency_limit_measured_at_the_server():
    with FakeChatServer("ok", models=["m"], latency_s=0.08) as s:
        with OpenAIBackend("m", base_url=s.base_url, max_concurrency=2) as backend:
            threads = [threading.Thread(target=backend.chat, args=(MSG,)) for _ in range(8)]
            for t in threads:
                t.start()
            for t in threads:
                t.join()
        assert len(s.requests) == 8
        assert s.max_in_flight == 2


def test_async_concurrency_limit_and_achat():
    with FakeChatServer(lambda m, b: m[-1]["content"].upper(), models=["m"], latency_s=0.08) as s:
        backend = OpenAIBackend("m", base_url=s.base_url, max_concurrency=3)

        async def run():
            calls = [backend.achat([{"role": "user", "content": f"q{i}"}]) for i in range(9)]
            results = await asyncio.gather(*calls)
            await backend.aclose()
            return [r.text for r in results]

        assert asyncio.run(run()) == [f"Q{i}" for i in range(9)]
        assert s.max_in_flight == 3


def test_async_retries_on_500():
    with FakeChatServer("ok", models=["m"]) as s:
        s.fail_next(502, 2)
        backend = OpenAIBackend("m", base_url=s.base_url, **FAST)
        assert run_owning_loop(backend.achat(MSG)).text == "ok"
        assert len(s.requests) == 3
        backend.close()


def test_run_owning_loop_closes_the_loops_async_client():
    with FakeChatServer("ok", models=["m"]) as s:
        backend = OpenAIBackend("m", base_url=s.base_url)

        async def two_calls():
            first = await backend.achat(MSG)
            ((client, _sem),) = backend._async.values()
            return first.text, (await backend.achat(MSG)).text, client

        first, second, client = run_owning_loop(two_calls())
        assert (first, second) == ("ok", "ok")
        assert client.is_closed and backend._async == {}  # closed before the loop ended
        backend.close()


def test_streaming_sync_and_async(server):
    with client(server) as backend:
        pieces = list(backend.stream(MSG))
        assert pieces == ["one"]
        pieces = list(backend.stream(MSG))
        assert pieces == ["two ", "two"]
        body = server.requests[-1]["body"]
        assert body["stream"] is True and body["stream_options"] == {"include_usage": True}
        assert backend.meter.drain()["completion_tokens"] == 3

        async def collect():
            return [p async for p in backend.astream(MSG)]

        assert run_owning_loop(collect()) == ["three ", "three ", "three"]
        with pytest.raises(ValueError, match="n=1"):
            list(backend.stream(MSG, n=2))


def test_constrained_choice_json_schema(server):
    choices = ["left", "right", "rotate"]
    with FakeChatServer("right", models=["m"]) as s, client(s) as backend:
        result = backend.chat(MSG, choices=choices)
        assert result.choice == "right" and result.constraint == "json_schema"
        assert json.loads(result.text) == {"choice": "right"}
        schema = s.requests[-1]["body"]["response_format"]["json_schema"]["schema"]
        assert schema["properties"]["choice"]["enum"] == choices


def test_constrained_choice_guided_choice_mode():
    with FakeChatServer("nonsense", models=["m"]) as s:
        with OpenAIBackend("m", base_url=s.base_url, structured="guided_choice") as backend:
            result = backend.chat(MSG, choices=["a b", "c"])
        body = s.requests[-1]["body"]
        assert body["guided_choice"] == ["a b", "c"]
        assert body["structured_outputs"] == {"choice": ["a b", "c"]}
        assert "response_format" not in body
        assert result.chosen == ["a b"] and result.constraint == "guided_choice"


def test_rejected_structured_output_falls_back_to_parsing_same_server():
    replies = ["I'd say: Rotate!", "hmm, no idea"]
    with FakeChatServer(replies, models=["m"], reject_structured=True) as s:
        with OpenAIBackend("m", base_url=s.base_url, **FAST) as backend:
            first = backend.chat(MSG, choices=["left", "rotate"])
            assert first.constraint == "parsed" and first.choice == "rotate"
            assert len(s.requests) == 2  # one rejected, one plain
            plain = s.requests[1]["body"]
            assert "response_format" not in plain
            assert plain["messages"][-1]["content"].endswith("verbatim:\nleft\nrotate")
            assert MSG[0]["content"] == "which way"  # the caller's messages are untouched
            second = backend.chat(MSG, choices=["left", "rotate"])
            assert len(s.requests) == 3  # remembered: no second rejection
            assert second.chosen == [None]  # unmatched replies are reported, not guessed
            assert second.text == "hmm, no idea"
