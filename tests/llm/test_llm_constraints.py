"""What the OpenAI backend learns from a server, and what it never does.

Structured output is learned per request kind and only from evidence about that kind: a
non-conforming 200, or a 400/422 naming the field. An unrelated 400 (an over-long prompt)
teaches nothing and is not resent. Keys and URLs come from the caller, never from the
``OPENAI_*`` environment variables. Every call is counted in the episode's ledger.
"""

import warnings

import pytest

from cosplay_agents.llm import (
    BackendError,
    FakeChatServer,
    ModelMismatchWarning,
    ModelNotFoundError,
    OpenAIBackend,
    episode_ledger,
)
from cosplay_agents.llm.transport import RetryLoop
from cosplay_agents.llm.wire import conformity, model_matches

MSG = [{"role": "user", "content": "which way"}]
MOVES = ["up", "down"]
FAST = {"backoff_base": 0.01, "backoff_max": 0.05}
LONG_PROMPT = "The prompt has 9000 tokens, but the model takes at most 8192, prompt and answer."


def posts(server):
    return [r["body"] for r in server.requests if r["method"] == "POST"]


def test_an_unrelated_400_teaches_nothing_and_is_not_resent():
    with FakeChatServer("up", models=["m"], profile="vllm") as s:
        backend = OpenAIBackend("m", base_url=s.base_url, **FAST)
        s.fail_next(400, body={"detail": LONG_PROMPT})
        with pytest.raises(BackendError, match="HTTP 400: The prompt has 9000 tokens"):
            backend.chat(MSG, choices=MOVES)
        assert len(posts(s)) == 1 and backend.capabilities == {}
        result = backend.chat(MSG, choices=MOVES)  # still structured
        assert "response_format" in posts(s)[-1] and result.constraint == "json_schema"
        assert backend.stats.snapshot()["faults"] == {"bad_request": 1}


def test_a_structured_rejection_is_learned_and_the_plain_request_sent_once():
    with FakeChatServer(["up", "hmm, no idea"], models=["m"], reject_structured=True) as s:
        backend = OpenAIBackend("m", base_url=s.base_url, **FAST)
        first = backend.chat(MSG, choices=MOVES)
        assert (first.constraint, first.choice, len(posts(s))) == ("parsed", "up", 2)
        assert "response_format" in posts(s)[0] and "response_format" not in posts(s)[1]
        second = backend.chat(MSG, choices=MOVES)
        assert len(posts(s)) == 3  # remembered: no second rejection
        assert second.chosen == [None] and second.text == "hmm, no idea"  # reported, not guessed
        assert backend.capabilities == {"json_schema": False}


def test_kinds_are_learned_separately():
    with FakeChatServer("up", models=["m"], profile="ollama") as s:  # json_schema yes, n no
        backend = OpenAIBackend("m", base_url=s.base_url, **FAST)
        result = backend.chat(MSG, choices=MOVES, n=2)
        assert result.chosen == ["up", "up"] and result.constraint == "json_schema"
        assert backend.capabilities == {"json_schema": True, "n": False}
        assert [b.get("n") for b in posts(s)] == [2, None]
    with FakeChatServer("up", models=["m"], profile="transformers") as s:
        backend = OpenAIBackend("m", base_url=s.base_url, **FAST)
        result = backend.chat(MSG, choices=MOVES, n=2)
        assert result.chosen == ["up", "up"] and result.constraint == "parsed"
        assert backend.capabilities == {"json_schema": False, "n": False}


def test_a_reply_cut_by_max_tokens_inside_the_schema_is_no_evidence():
    with FakeChatServer("down", models=["m"], profile="vllm") as s:
        backend = OpenAIBackend("m", base_url=s.base_url, **FAST)
        cut = backend.chat(MSG, choices=MOVES, max_tokens=2)
        assert cut.text == '{"' and cut.finish_reasons == ["length"]
        assert (cut.constraint, cut.choice) == ("parsed", None)
        assert backend.capabilities == {}  # neither honoured nor ignored
        assert backend.chat(MSG, choices=MOVES).constraint == "json_schema"


def test_conformity_rules():
    assert conformity('{"choice": "up"}', "json_schema", MOVES, "stop") == "up"
    assert conformity('{"choice": "left"}', "json_schema", MOVES, "stop") is None
    assert conformity('{"choice": "up", "x": 1}', "json_schema", MOVES, "stop") is None
    assert conformity("up", "json_schema", MOVES, "stop") is None
    assert conformity('{"cho', "json_schema", MOVES, "length") == ""
    assert conformity('{"cho', "json_schema", MOVES, "stop") is None
    assert conformity(" down ", "guided_choice", MOVES, "stop") == "down"
    assert conformity("do", "guided_choice", MOVES, "length") == ""
    assert conformity("go down", "guided_choice", MOVES, "stop") is None


def test_n_refused_with_a_400_is_emulated():
    with FakeChatServer(["a", "b"], models=["m"]) as s:
        backend = OpenAIBackend("m", base_url=s.base_url, **FAST)
        s.fail_next(400, body={"error": {"message": "n must be 1 for this model"}})
        result = backend.chat(MSG, n=2, seed=10)
        assert result.texts == ["a", "b"]
        assert [(b.get("n"), b.get("seed")) for b in posts(s)] == [(2, 10), (None, 10), (None, 11)]
        stats = backend.stats.snapshot()
        assert stats["faults"] == {"n_rejected": 1} and stats["n"] == {"emulated": 1}


@pytest.mark.parametrize(
    ("status", "message"),
    [
        (500, "model 'ghost' not found"),
        (400, "Server is pinned to 'm'; requested 'ghost'."),
        (422, "Unknown model: ghost"),
    ],
)
def test_model_not_found_from_the_body(status, message):
    with FakeChatServer("x", models=["m"]) as s:
        backend = OpenAIBackend("m", base_url=s.base_url, **FAST)
        s.fail_next(status, body={"error": {"message": message}})
        with pytest.raises(ModelNotFoundError, match=f"HTTP {status}"):
            backend.chat(MSG)
        assert len(posts(s)) == 1  # recognised at once, not retried as a server error


def test_a_reply_from_another_model_is_counted_and_warned_once():
    with FakeChatServer("ok", models=["m"], answer_as="other-model") as s:
        backend = OpenAIBackend("m", base_url=s.base_url)
        with pytest.warns(ModelMismatchWarning, match="asked for model 'm'.*'other-model'"):
            assert backend.chat(MSG).model == "other-model"
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            backend.chat(MSG)  # not warned again
        assert backend.stats.snapshot()["model_mismatches"] == 2
    assert model_matches("gpt-4o-2024-08-06", "gpt-4o") and model_matches("llama3:latest", "llama3")
    assert not model_matches("qwen", "llama3")


def test_no_key_or_url_is_taken_from_the_openai_environment(monkeypatch):
    monkeypatch.setenv("OPENAI_API_KEY", "sk-env-secret")
    monkeypatch.setenv("OPENAI_ORG_ID", "org-env")
    monkeypatch.setenv("OPENAI_BASE_URL", "http://127.0.0.1:9/v1")
    with FakeChatServer("ok", models=["m"]) as s:
        OpenAIBackend("m", base_url=s.base_url).chat(MSG)
        sent = s.requests[-1]
        assert sent["authorization"] is None  # the env key never travels
        with pytest.raises(BackendError, match="no base URL given"):
            OpenAIBackend("m")
        monkeypatch.setenv("COSPLAY_LLM_API_KEY", "sk-cosplay")
        OpenAIBackend("m", base_url=s.base_url).chat(MSG)
        assert s.requests[-1]["authorization"] is None  # our key belongs to our URL only
        monkeypatch.setenv("COSPLAY_LLM_BASE_URL", s.base_url)
        OpenAIBackend("m").chat(MSG)
        assert s.requests[-1]["authorization"] == "Bearer sk-cosplay"


def test_the_episode_ledger_counts_what_each_backend_did():
    with FakeChatServer("up", models=["m"], profile="transformers") as s:
        backend = OpenAIBackend("m", base_url=s.base_url, max_retries=2, **FAST)
        backend.chat(MSG)  # outside any episode: run totals only
        with episode_ledger() as ledger:
            s.fail_next(503, 1)
            backend.chat(MSG, choices=MOVES)
            backend.chat(MSG, choices=MOVES, n=2)
        entry = ledger.as_dict({"openai:m": 1})["openai:m"]
        assert entry == {
            "calls": 2,
            "requests": 4,  # one retry, and the second of two samples emulated
            "retries": 1,
            "faults": {"http_5xx": 1},
            "constraint": {"json_schema": {"honoured": 0, "not_honoured": 1}},
            "parsed": 1,
            "n": {"emulated": 1},
            "model_mismatches": 0,
            "fallbacks": 1,
        }
        assert backend.stats.snapshot()["calls"] == 3


def test_jitter_is_seeded():
    def waits(seed):
        loop = RetryLoop("x", 5, 0.5, 30.0, seed)
        return [loop.delay(k, _fault()) for k in range(5)]

    assert waits(7) == waits(7) != waits(8)
    assert all(0.25 * 2**k <= w < 0.5 * 2**k for k, w in enumerate(waits(7)))


def _fault():
    from cosplay_agents.llm.transport import Fault

    return Fault("http_5xx", "x")
