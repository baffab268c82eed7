import threading

import pytest

from cosplay_agents.core.chat import check_options, resolve_options
from cosplay_agents.core.replies import match_choice
from cosplay_agents.llm import ChatBackend, FakeChatServer, Usage, UsageMeter, make_backend

CHOICES = ["move left", "move right", "left", "rotate"]


@pytest.mark.parametrize(
    ("reply", "expected"),
    [
        ('{"choice": "rotate"}', "rotate"),
        ("Move Left.", "move left"),
        ("  LEFT  ", "left"),
        ("rotate\nbecause the piece is stuck", "rotate"),
        ("I think we should move right now.", "move right"),
        ("Best: move left (it clears a line)", "move left"),
        ("left or rotate, hard to say", None),
        ("2", None),
        ("", None),
        ("jump", None),
    ],
)
def test_match_choice(reply, expected):
    assert match_choice(reply, CHOICES) == expected


def test_check_options_names_the_bad_option():
    msgs = [{"role": "user", "content": "hi"}]
    with pytest.raises(ValueError, match="messages"):
        check_options([], 1, 0.0, 1.0, 8, None)
    with pytest.raises(ValueError, match="n must"):
        check_options(msgs, 0, 0.0, 1.0, 8, None)
    with pytest.raises(ValueError, match="top_p"):
        check_options(msgs, 1, 0.0, 0.0, 8, None)
    with pytest.raises(ValueError, match="choices"):
        check_options(msgs, 1, 0.0, 1.0, 8, "left")
    with pytest.raises(ValueError, match="distinct"):
        check_options(msgs, 1, 0.0, 1.0, 8, ["a", "a"])
    with pytest.raises(TypeError, match="temprature"):
        resolve_options({"temprature": 0.5})


def test_usage_meter_sums_per_adapter_and_drains():
    meter = UsageMeter()
    threads = [
        threading.Thread(target=lambda: [meter.record(Usage(3, 2, 0.5), "a") for _ in range(100)])
        for _ in range(4)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    meter.record(Usage(1, 1, 0.25))
    out = meter.drain()
    assert out["calls"] == 401
    assert out["prompt_tokens"] == 1201
    assert out["completion_tokens"] == 801
    assert out["latency_s"] == pytest.approx(200.25)
    assert out["by_adapter"]["a"]["calls"] == 400
    assert out["by_adapter"]["base"] == {
        "calls": 1,
        "prompt_tokens": 1,
        "completion_tokens": 1,
        "latency_s": 0.25,
    }
    assert meter.drain()["calls"] == 0


def test_factory_forms_and_errors():
    with pytest.raises(ValueError, match="accepted forms: smollm2, local:PATH, openai:MODEL"):
        make_backend("gpt-4")
    with pytest.raises(ValueError, match="accepted forms"):
        make_backend("openai:")
    backend = make_backend("fake", script=["hello world"])
    try:
        assert isinstance(backend, ChatBackend)
        result = backend.chat([{"role": "user", "content": "hi"}])
        assert result.text == "hello world"
        assert backend.meter.drain()["completion_tokens"] == 2
        server = backend.server
    finally:
        backend.close()
    assert isinstance(server, FakeChatServer)
    assert server._stop.is_set()


def test_openai_backend_requires_base_url(monkeypatch):
    from cosplay_agents.llm import BackendError, OpenAIBackend

    for var in ("COSPLAY_LLM_BASE_URL", "OPENAI_BASE_URL"):
        monkeypatch.delenv(var, raising=False)
    with pytest.raises(BackendError, match="no base URL given"):
        OpenAIBackend("m")
    monkeypatch.setenv("OPENAI_BASE_URL", "http://127.0.0.1:9/v1")
    with pytest.raises(BackendError, match="no base URL given"):
        OpenAIBackend("m")  # the SDK's own variables are never read
    monkeypatch.setenv("COSPLAY_LLM_BASE_URL", "http://127.0.0.1:9/v1")
    monkeypatch.setenv("COSPLAY_LLM_API_KEY", "k-env")
    backend = OpenAIBackend("m")
    assert backend.base_url == "http://127.0.0.1:9/v1"
    assert backend._headers["Authorization"] == "Bearer k-env"
    backend.close()
