"""Keys are refused at load (suite and command line) and redacted from everything written.

One case per vector: an option named like a key, a header, a URL's user-info, a URL's query,
a request body, a label; and what an agent built from Python code (bypassing the load-time
check) or an exception message would leak into a record.
"""

import asyncio

import pytest

from cosplay_agents.harness.agents import register_agent
from cosplay_agents.harness.run.records import record_path
from cosplay_agents.harness.run.runner import run_episode
from cosplay_agents.harness.secrets import find_secret, public_options, redact_text
from cosplay_agents.harness.suite.load import EpisodeSpec, SuiteError, load_suite, parse_suite

KEY = "sk-live0123456789abcdefABCDEF"


class Leaky:
    """A policy whose error quotes its URL (as HTTP client errors do)."""

    def __init__(self, **options):
        self.options = options

    def reset(self, seed=None):
        pass

    def act(self, observation, info):
        raise ConnectionError(f"cannot reach {self.options.get('url')} (header Bearer {KEY})")


register_agent("leaky", lambda game, seed=None, **options: Leaky(**options), replace=True)


def _suite(options, label=None):
    agent = {"name": "leaky", "options": options}
    if label is not None:
        agent["label"] = label
    return parse_suite({"name": "t", "agents": [agent], "games": {"2048": {}}})


@pytest.mark.parametrize(
    ("options", "key", "why"),
    [
        ({"api_key": "abc"}, "api_key", "holds a key"),
        ({"token": "abc"}, "token", "holds a key"),
        ({"headers": {"Authorization": "Bearer abc"}}, "headers.Authorization", "holds a key"),
        ({"headers": {"X-Api-Key": "abc"}}, "headers.X-Api-Key", "holds a key"),
        ({"headers": {"X-Custom": f"Bearer {KEY}"}}, "headers.X-Custom", "shaped like a key"),
        ({"base_url": "https://me:pw@llm.example/v1"}, "base_url", "user-info"),
        ({"base_url": "https://llm.example/v1?api_key=abc"}, "base_url", "query holds a key"),
        ({"extra_body": {"metadata": [1, {"note": KEY}]}}, "extra_body.metadata[1].note", "key"),
    ],
)
def test_key_in_options_is_refused_at_load(options, key, why):
    with pytest.raises(SuiteError) as info:
        _suite(options)
    message = str(info.value)
    assert message.startswith(f"agents[0].options.{key}: "), message
    assert why in message and "api_key_env" in message


def test_key_in_label_and_cosplay_url_are_refused():
    with pytest.raises(SuiteError, match=r"^agents\[0\]\.label: a value shaped like a key"):
        _suite({}, label=f"mine {KEY}")
    cosplay = {"name": "cosplay", "options": {"llm": "openai:m", "base_url": "http://u:p@h/v1"}}
    with pytest.raises(SuiteError, match=r"^agents\[0\]\.options\.base_url: a URL with user-info"):
        parse_suite({"name": "t", "agents": [cosplay], "games": {"2048": {}}})


@pytest.mark.parametrize(
    ("flags", "flag"),
    [
        ({"agent_options": {"cosplay": {"base_url": "http://h/v1?token=abc"}}}, "--base-url"),
        ({"opponent_options": {"base_url": "http://me:pw@h/v1"}}, "--opponent-base-url"),
    ],
)
def test_key_on_the_command_line_is_refused(flags, flag):
    suite = load_suite("smoke")
    if "opponent_options" in flags:
        suite = suite.override(opponents="cosplay")
    with pytest.raises(SuiteError) as info:
        suite.override(**flags)
    assert str(info.value).startswith(f"{flag}: "), str(info.value)


def test_plain_options_are_not_mistaken_for_keys():
    options = {
        "llm": "openai:Qwen2.5-7B-Instruct",
        "base_url": "http://127.0.0.1:8000/v1?model=x",
        "api_key_env": "OPENAI_API_KEY",
        "max_tokens": 64,
        "bank": "runs/x/skills/2048.json",
        "revision": "0123456789abcdef0123456789abcdef01234567",
    }
    assert find_secret(options) is None
    assert public_options(options) == options


def test_redaction_of_text_and_options():
    text = f"GET https://me:pw@h/v1?api_key=abc&x=1 failed, Authorization: Bearer {KEY}"
    assert redact_text(text) == (
        "GET https://[redacted]@h/v1?api_key=[redacted]&x=1 failed, Authorization: [redacted]"
    )
    assert public_options({"a": {"token": "x", "b": [f"{KEY}"]}, "c": 1}) == {
        "a": {"b": ["[redacted]"]},
        "c": 1,
    }


def test_nothing_secret_reaches_a_record(tmp_path):
    """An agent built from Python (no load-time check) and an error quoting its URL."""
    url = "https://me:hunter2@llm.example/v1?api_key=abc123"
    spec = EpisodeSpec(
        suite="t",
        agent="leaky",
        agent_name="leaky",
        agent_options={"url": url, "token": "abc123", "headers": {"X-Api-Key": "abc123"}},
        game="2048",
        seat="player",
        seed=0,
        opponents={},
        max_steps=3,
        env_kwargs={},
    )
    record = asyncio.run(run_episode(spec, tmp_path))
    assert record["status"] == "failed"
    text = record_path(tmp_path, spec.episode_id).read_text()
    for secret in ("hunter2", "abc123", KEY):
        assert secret not in text
    assert record["agent_options"] == {
        "url": "https://[redacted]@llm.example/v1?api_key=[redacted]",
        "headers": {},
    }
    assert record["error"] == (
        "ConnectionError: cannot reach https://[redacted]@llm.example/v1?api_key=[redacted] "
        "(header [redacted])"
    )
