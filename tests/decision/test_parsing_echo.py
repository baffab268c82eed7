"""Replies that echo the prompt, and numbers too long to be numbers.

The prompts here are the agent's own, built from real env observations, so the echoed text
is exactly what a small model copies: the 2048 board and its stats, the legal list, the
Diplomacy order list.
"""

import gymnasium as gym
import pytest

import cosplay_envs  # noqa: F401  (registers the envs)
from cosplay_agents.decision import SkillAgent
from cosplay_agents.decision.parsing import (
    drop_echo,
    parse_choice,
    parse_diplomacy_orders,
    parse_message_action,
)
from cosplay_agents.decision.prompts import action_messages, orders_messages
from cosplay_agents.llm import make_backend

MOVES = ["up", "right", "down", "left"]
TEAMS = ["propose 0,1", "propose 0,2", "propose 1,2", "propose 3,4"]


@pytest.fixture(scope="module")
def prompt_2048():
    env = gym.make("cosplay/2048-v0")
    obs, info = env.reset(seed=0)
    messages = action_messages(
        "2048", summary="score=0 | max_tile=4 | empty_cells=14", intention="", skill_text="",
        history=[], view=obs["text"], options=MOVES,
    )  # fmt: skip
    env.close()
    assert "Max tile: 4" in messages[1]["content"]
    assert "      4      .      .      ." in messages[1]["content"]
    return messages


def test_a_reply_that_echoes_the_whole_prompt_names_nothing(prompt_2048):
    echo = prompt_2048[1]["content"]
    assert parse_choice(echo, MOVES).ok  # without the prompt, a number of the board is read
    assert parse_choice(echo, MOVES, prompt=prompt_2048) == parse_choice("", MOVES)


@pytest.mark.parametrize(
    ("tail", "index", "method"),
    [
        ("ACTION: 2", 1, "label"),
        ("INTENTION: [MERGE] merge\nACTION: left", 3, "label"),
        ("I would slide down now.", 2, "words"),
        ("I choose 3", 2, "number"),
    ],
)
def test_the_answer_after_an_echo_is_read(prompt_2048, tail, index, method):
    reply = prompt_2048[1]["content"] + "\n" + tail
    got = parse_choice(reply, MOVES, prompt=prompt_2048)
    assert (got.index, got.method) == (index, method)
    got = parse_choice(tail + "\n" + prompt_2048[0]["content"], MOVES, prompt=prompt_2048)
    assert (got.index, got.method) == (index, method)


@pytest.mark.parametrize(
    "reply",
    [
        "Max tile: 4",
        "Max tile: 4, so keep it in the corner",
        "The state says max_tile=4 and empty_cells=14.",
        "Moves: 1. up: merges 0, +0 points, 14 empty, corner 1, 7 ordered, 0 pairs\n"
        "2. right: merges 0, +0 points, 14 empty, corner 0, 7 ordered, 0 pairs",
        "      4      .      .",
        "ACTION: <number of the chosen action>",
        "up\nright\ndown\nleft",  # the choice list a backend appends when it parses
    ],
)
def test_numbers_echoed_from_the_prompt_are_never_the_action(prompt_2048, reply):
    assert not parse_choice(reply, MOVES, prompt=prompt_2048).ok


def test_one_copied_option_line_is_an_answer(prompt_2048):
    line = "2. right: merges 0, +0 points, 14 empty, corner 0, 7 ordered, 0 pairs"
    got = parse_choice(line, MOVES, prompt=prompt_2048)
    assert got.index == 1
    assert parse_choice("left\nleft", MOVES, prompt=prompt_2048).index == 3
    assert drop_echo("Score: 0\nhello", prompt_2048) == "hello"
    assert drop_echo("Score: 0", None) == "Score: 0"


def test_diplomacy_order_list_echo():
    legal = {"A BUD": ["A BUD - GAL", "A BUD H"], "A VIE": ["A VIE - TRI", "A VIE H"]}
    messages, flat = orders_messages(
        "diplomacy", summary="s", intention="", skill_text="", history=[], view="",
        legal_orders=legal,
    )  # fmt: skip
    listing = "\n".join(f"  {i}. {o}" for i, o in enumerate(flat, 1))
    assert parse_diplomacy_orders(listing, legal, flat)[0]  # without the prompt: taken
    assert parse_diplomacy_orders(listing, legal, flat, prompt=messages) == ({}, "unparsed")
    chosen, method = parse_diplomacy_orders(listing + "\nACTION: 2, 3", legal, flat,
                                            prompt=messages)  # fmt: skip
    assert (chosen, method) == ({"A BUD": "A BUD H", "A VIE": "A VIE - TRI"}, "number")


def test_the_agent_falls_back_on_an_echoed_prompt_instead_of_reading_the_board():
    backend = make_backend("fake", script=lambda messages, body: messages[-1]["content"],
                           profile="transformers")  # fmt: skip
    env = gym.make("cosplay/2048-v0")
    try:
        obs, info = env.reset(seed=0)
        agent = SkillAgent(backend, "2048", seed=0, constrained=True)
        action = agent.act(obs, info)
        (record,) = agent.records
        assert (record.parse, record.fallback, action) == ("fallback", True, 0)
        assert record.calls[0].constraint == "parsed"  # the server ignored the schema
    finally:
        env.close()
        backend.close()


@pytest.mark.parametrize(
    "reply",
    ["9" * 4300, "ACTION: " + "9" * 5000, "1" * 4301 + ".", "choose " + "7" * 10_000],
)
def test_huge_numbers_give_the_fallback_not_a_value_error(reply):
    assert parse_choice(reply, MOVES) == parse_choice("no idea", MOVES)


def test_huge_numbers_in_message_and_order_readers():
    assert parse_message_action("propose " + "9" * 5000, TEAMS, []) == (None, "unparsed")
    assert parse_message_action("ACTION: " + "9" * 5000, ["pass"], ["say <message>"]) == (
        None,
        "unparsed",
    )
    legal = {"A BUD": ["A BUD H"]}
    assert parse_diplomacy_orders("ACTION: " + "9" * 5000, legal, ["A BUD H"]) == ({}, "unparsed")
