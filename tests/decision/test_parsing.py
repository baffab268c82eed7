"""Parsing messy replies into legal actions, per game."""

from __future__ import annotations

import pytest

from cosplay_agents.decision.parsing import (
    parse_choice,
    parse_diplomacy_orders,
    parse_intention,
    parse_message_action,
    strip_think,
)

MOVES = ["up", "right", "down", "left"]
TETRIS = ["rot0_col0", "rot0_col1", "rot1_col3", "rot2_col3"]
CANDY = ["((1,1),(2,1))", "((1,2),(2,2))", "((1,6),(2,6))"]
TEAMS = ["propose 0,1", "propose 0,2", "propose 1,2", "propose 3,4"]


@pytest.mark.parametrize(
    ("reply", "options", "index", "method"),
    [
        ("INTENTION: [MERGE] go\nACTION: 2", MOVES, 1, "label"),
        ("Action: left", MOVES, 3, "label"),
        ("**ACTION:** `down`", MOVES, 2, "label"),
        ("<think>maybe 1? no</think>ACTION: 4", MOVES, 3, "label"),
        ("LEFT.", MOVES, 3, "exact"),
        ("I think we should move right to keep the corner.", MOVES, 1, "words"),
        ("3.", MOVES, 2, "number"),
        ("The best is option (4)", MOVES, 3, "number"),
        ("ACTION: rot1_col3", TETRIS, 2, "label"),
        ("ACTION: 3", TETRIS, 2, "label"),
        ("place rot2 col3", TETRIS, 3, "words"),
        ("rot1_cl3", TETRIS, 2, "fuzzy"),
        ("ACTION: ((1,2),(2,2))", CANDY, 1, "label"),
        ("ACTION: 2", CANDY, 1, "label"),
        ("ACTION: propose 1,2", TEAMS, 2, "label"),
        ("ACTION: 4", TEAMS, 3, "label"),
    ],
)
def test_parse_choice(reply: str, options: list[str], index: int, method: str) -> None:
    got = parse_choice(reply, options)
    assert (got.index, got.method) == (index, method)


@pytest.mark.parametrize("reply", ["", "   ", "I am not sure what to do", "ACTION: 9", "<think>"])
def test_unusable_replies_give_none(reply: str) -> None:
    got = parse_choice(reply, MOVES)
    assert got.index is None and not got.ok


def test_skill_label() -> None:
    got = parse_choice("REASONING: holes first\nSKILL: 2", ["a", "b", "c"], label="SKILL")
    assert (got.index, got.method) == (1, "label")


def test_strip_think() -> None:
    assert strip_think("<think>x\ny</think> ACTION: 1") == "ACTION: 1"
    assert strip_think("```\nACTION: 1\n```") == "ACTION: 1"


@pytest.mark.parametrize(
    ("reply", "expected"),
    [
        ("INTENTION: [merge] combine the 8s\nACTION: 1", "[MERGE] combine the 8s"),
        ("[CLEAR] clear the bottom rows ACTION: 2", "[CLEAR] clear the bottom rows"),
        ("SURVIVE: keep cells free", "[SURVIVE] keep cells free"),
        ("ACTION: 1", None),
        ("INTENTION: [WIN] everything", None),
    ],
)
def test_parse_intention(reply: str, expected: str | None) -> None:
    assert parse_intention(reply) == expected


def test_intention_is_cut_to_15_words() -> None:
    got = parse_intention("INTENTION: [EXPLORE] " + " ".join(f"w{i}" for i in range(30)))
    assert got is not None and len(got.split()) == 16


AVALON_TALK = ["pass", "say I am on the good side.", "say I trust player 1."]


def test_avalon_free_message_and_options() -> None:
    templates = ["say <message>"]
    got = parse_message_action("ACTION: say player 3 rejected twice, be careful", AVALON_TALK,
                               templates)  # fmt: skip
    assert got == ("say player 3 rejected twice, be careful", "template")
    assert parse_message_action("ACTION: 1", AVALON_TALK, templates) == ("pass", "label")
    assert parse_message_action("Say: I trust player 1", AVALON_TALK, templates)[0] == (
        "say I trust player 1."
    )
    long = parse_message_action("say " + "x" * 500, AVALON_TALK, templates)[0]
    assert long is not None and len(long) == 4 + 240
    assert parse_message_action("hmm", AVALON_TALK, templates) == (None, "unparsed")


def test_avalon_votes_and_teams() -> None:
    assert parse_message_action("I approve of this team.", ["approve", "reject"], [])[0] == (
        "approve"
    )
    assert parse_message_action("ACTION: 2", ["approve", "reject"], [])[0] == "reject"
    assert parse_message_action("propose 3,4", TEAMS, [])[0] == "propose 3,4"


def test_diplomacy_press_several_recipients() -> None:
    options = ["PASS"]
    templates = ["to ALL: <message>", "to FRANCE: <message>", "to ITALY: <message>"]
    reply = "to FRANCE: let us ally\nto italy: stay out of TYR\nto FRANCE: again"
    got, method = parse_message_action(reply, options, templates)
    assert method == "template"
    assert got == "to FRANCE: let us ally\nto ITALY: stay out of TYR"
    assert parse_message_action("PASS", options, templates) == ("PASS", "exact")


LEGAL = {
    "A BUD": ["A BUD - GAL", "A BUD - SER", "A BUD H"],
    "A VIE": ["A VIE - TRI", "A VIE H"],
    "F TRI": ["F TRI - ADR", "F TRI H"],
}
FLAT = [o for unit in sorted(LEGAL) for o in LEGAL[unit]]


def test_diplomacy_orders_by_number() -> None:
    chosen, method = parse_diplomacy_orders("ACTION: 2, 4, 6", LEGAL, FLAT)
    assert chosen == {"A BUD": "A BUD - SER", "A VIE": "A VIE - TRI", "F TRI": "F TRI - ADR"}
    assert method == "number"


def test_diplomacy_orders_by_text_first_per_unit_wins() -> None:
    reply = "Orders:\na bud - gal\n2. A VIE H\nA BUD H\nF TRI - XYZ"
    chosen, method = parse_diplomacy_orders(reply, LEGAL, FLAT)
    assert chosen == {"A BUD": "A BUD - GAL", "A VIE": "A VIE H"}
    assert method == "text"


def test_diplomacy_orders_unusable() -> None:
    assert parse_diplomacy_orders("attack everyone", LEGAL, FLAT) == ({}, "unparsed")
