"""Unit tests of the pure Diplomacy helpers: no engine needed."""

from __future__ import annotations

import numpy as np
import pytest

from cosplay_envs.core import ScenarioError
from cosplay_envs.diplomacy import board
from cosplay_envs.diplomacy import text as dt


@pytest.mark.parametrize(
    ("line", "expected"),
    [
        ("a par - bur", "A PAR - BUR"),
        ("A PAR->BUR", "A PAR - BUR"),
        ("A PAR-BUR", "A PAR - BUR"),
        ("F BRE - MID", "F BRE - MID"),  # aliases are the engine's job
        ("1. F STP(SC) -> BOT.", "F STP/SC - BOT"),
        ("f bul/ec s f ank - con", "F BUL/EC S F ANK - CON"),  # the space after a coast stays
        ("F SPA ( NC ) - MAO", "F SPA/NC - MAO"),
        ("- army PAR move to BUR", "A PAR - BUR"),
        ("A PAR HOLD", "A PAR H"),
        ("fleet BRE supports army PAR to PIC", "F BRE S A PAR - PIC"),
        ("A BUR retreat MAR", "A BUR R MAR"),
        ("build army PAR", "A PAR B"),
        ("disband fleet KIE", "F KIE D"),
        ("  waive ", "WAIVE"),
    ],
)
def test_normalise_order(line: str, expected: str) -> None:
    assert dt.normalise_order(line) == expected


@pytest.mark.parametrize(
    ("order", "ok"),
    [
        ("A PAR - BUR", True),
        ("F STP/SC - BOT", True),
        ("A MAR S A PAR - BUR", True),
        ("WAIVE", True),
        ("A 1 - 2", False),
        ("- - -", False),
        ("S", False),
        ("A", False),
        ("HELLO WORLD", False),
        ("A PAR - " + "X" * 80, False),
    ],
)
def test_plausible_order(order: str, ok: bool) -> None:
    assert dt.plausible_order(order) is ok


def test_order_lines_split_on_newlines_and_semicolons() -> None:
    assert dt.order_lines("A PAR - BUR;F BRE H\r\n\n  A MAR H  \x0b") == [
        "A PAR - BUR",
        "F BRE H",
        "A MAR H",
    ]


def test_unit_location_folds_coasts() -> None:
    assert dt.unit_location("F STP/SC") == "STP"
    assert dt.unit_location("A PAR") == "PAR"


def test_parse_messages_private_global_and_rejections() -> None:
    action = "\n".join(
        [
            "to france: let us ally",
            "To ALL:   peace in our time ",
            "PASS",
            "hello there",
            "to AUSTRIA: talking to myself",
            "to ITALY: italy is eliminated",
            "to GERMANY:",
            "to ENGLAND: " + "x" * 600,
        ]
    )
    sent, rejected = dt.parse_messages(
        action, "AUSTRIA", ["AUSTRIA", "ENGLAND", "FRANCE", "GERMANY"], 2, "S1901M"
    )
    assert sent == [
        {"phase": "S1901M", "round": 2, "sender": "AUSTRIA", "recipient": "FRANCE",
         "text": "let us ally"},
        {"phase": "S1901M", "round": 2, "sender": "AUSTRIA", "recipient": "ALL",
         "text": "peace in our time"},
        {"phase": "S1901M", "round": 2, "sender": "AUSTRIA", "recipient": "ENGLAND",
         "text": "x" * dt.MAX_MESSAGE_CHARS},
    ]  # fmt: skip
    assert [r["reason"] for r in rejected] == [
        "not a message: write 'to POWER: text'",
        "cannot message yourself AUSTRIA",
        "unknown recipient ITALY",
        "empty message",
        "message cut to 500 characters",
    ]


def test_parse_messages_caps_messages_and_cleans_characters() -> None:
    action = "\n".join(f"to FRANCE: m{i}\u00e9" for i in range(dt.MAX_MESSAGES_PER_TURN + 2))
    sent, rejected = dt.parse_messages(action, "ENGLAND", ["ENGLAND", "FRANCE"], 1, "F1901M")
    assert len(sent) == dt.MAX_MESSAGES_PER_TURN
    assert sent[0]["text"] == "m0?"
    assert [r["reason"] for r in rejected] == ["too many messages this turn"] * 2
    assert dt.parse_messages("", "ENGLAND", ["FRANCE"], 1, "S1901M") == ([], [])
    assert dt.parse_messages("PASS", "ENGLAND", ["FRANCE"], 1, "S1901M") == ([], [])


def test_visible_messages_private_reach_only_sender_and_recipient() -> None:
    messages = [
        {"sender": "AUSTRIA", "recipient": "FRANCE", "text": "secret", "round": 1},
        {"sender": "GERMANY", "recipient": "ALL", "text": "public", "round": 1},
    ]
    texts = {p: [m["text"] for m in dt.visible_messages(messages, p)] for p in dt.POWERS}
    assert texts["AUSTRIA"] == ["secret", "public"]
    assert texts["FRANCE"] == ["secret", "public"]
    assert texts["ENGLAND"] == ["public"]
    assert texts["GERMANY"] == ["public"]


def test_message_templates() -> None:
    assert dt.message_templates("FRANCE", ["AUSTRIA", "FRANCE", "TURKEY"]) == [
        "PASS",
        "to ALL: <message>",
        "to AUSTRIA: <message>",
        "to TURKEY: <message>",
    ]


GRAPH = {
    "PAR": ["BUR", "GAS", "PIC"],
    "BUR": ["MUN", "PAR"],
    "GAS": ["PAR"],
    "PIC": ["PAR"],
    "MUN": ["BUR", "KIE"],
    "KIE": ["MUN"],
}


def _position() -> tuple[dict[str, list[str]], dict[str, list[str]]]:
    units = {p: [] for p in dt.POWERS}
    centres = {p: [] for p in dt.POWERS}
    units["FRANCE"] = ["A PIC"]
    units["GERMANY"] = ["A BUR", "F KIE"]
    centres["FRANCE"] = ["PAR", "GAS"]
    centres["GERMANY"] = ["MUN", "KIE", "BUR"]
    return units, centres


def test_threatened_homes_and_predicates_exact() -> None:
    units, centres = _position()
    assert board.threatened_homes("FRANCE", units, centres, ["PAR", "GAS"], GRAPH) == ["PAR"]
    facts = board.power_predicates("FRANCE", "W1901A", units, centres, ["PAR", "GAS"], 3, GRAPH)
    assert facts == {
        "phase_type": "A",
        "season": "W",
        "year": 1901,
        "centres": 2,
        "centre_change": -1,
        "units": 1,
        "fleets": 0,
        "armies": 1,
        "home_centres_held": 2,
        "home_centres_lost": 0,
        "threatened_home_centres": 1,
        "enemy_units_adjacent": 1,
        "neighbour_powers": 1,
        "strongest_neighbour": "germany",
        "strongest_neighbour_centres": 3,
        "builds_pending": 1,
        "disbands_pending": 0,
        "is_leader": False,
        "eliminated": False,
        "solo_win": False,
    }
    germany = board.power_predicates("GERMANY", "COMPLETED", units, centres, ["MUN"], 3, GRAPH)
    assert germany["is_leader"] is True and germany["phase_type"] == ""
    assert germany["builds_pending"] == 0  # only adjustment phases have builds
    italy = board.power_predicates("ITALY", "S1902M", units, centres, ["ROM"], 0, GRAPH)
    assert italy["eliminated"] is True and italy["home_centres_lost"] == 1


def test_phase_facts_match_the_per_power_helpers() -> None:
    units, centres = _position()
    units["GERMANY"].append("F STP/SC")  # a coast folds into its province
    homes = {p: [] for p in dt.POWERS} | {"FRANCE": ["PAR", "GAS"], "GERMANY": ["MUN", "KIE"]}
    previous = {"FRANCE": 3, "GERMANY": 2}
    assert board.unit_owners(units) == {
        "PIC": "FRANCE", "BUR": "GERMANY", "KIE": "GERMANY", "STP": "GERMANY",
    }  # fmt: skip
    facts, threatened = board.phase_facts(
        "F1901M", units, centres, homes, previous, board.province_bits(GRAPH)
    )
    assert threatened["FRANCE"] == ["PAR"] and threatened["GERMANY"] == []
    for p in dt.POWERS:
        assert threatened[p] == board.threatened_homes(p, units, centres, homes[p], GRAPH)
        assert facts[p] == board.power_predicates(
            p, "F1901M", units, centres, homes[p], previous.get(p, 0), GRAPH
        )


def test_province_graph_folds_coasts_and_distances() -> None:
    loc_abut = {"spa": ["POR", "GAS"], "SPA/NC": ["MAO", "POR"], "POR": ["spa", "MAO"], "MAO": []}
    graph = board.province_graph(loc_abut)
    assert graph == {"MAO": [], "POR": ["MAO", "SPA"], "SPA": ["GAS", "MAO", "POR"]}
    assert board.distances(GRAPH, ["KIE"]) == {
        "KIE": 0, "MUN": 1, "BUR": 2, "PAR": 3, "GAS": 4, "PIC": 4,
    }  # fmt: skip


def test_boards_encode_units_centres_and_observer() -> None:
    units, centres = _position()
    rows = {loc: i for i, loc in enumerate(sorted(GRAPH))}
    retreats = {p: [] for p in dt.POWERS}
    retreats["FRANCE"] = ["A GAS"]
    flat = board.common_board(rows, "F1903R", units, retreats, centres, ["MUN", "PAR", "KIE"])
    common = np.frombuffer(flat, np.int8).reshape(-1, board.CHANNELS)
    assert common.shape == (len(rows) + 1, board.CHANNELS) and common.dtype == np.int8
    assert common[rows["BUR"]].tolist() == [4, 1, 0, 0, 4, 0, 0, 0]
    assert common[rows["KIE"]].tolist() == [4, 2, 0, 0, 4, 1, 0, 0]
    assert common[rows["GAS"]].tolist() == [0, 0, 3, 1, 3, 0, 0, 0]
    assert common[-1].tolist() == [1, 1, 2, 0, 0, 0, 0, 0]
    mine = board.player_board(flat, "FRANCE", [rows["PIC"]], [rows["PAR"]], 1, 2, 7)
    assert mine.flags.writeable and mine.dtype == np.int8
    assert mine[rows["PIC"]].tolist() == [3, 1, 0, 0, 0, 0, 0, 1]
    assert mine[rows["PAR"], 6] == 1 and mine[rows["BUR"], 7] == 0
    assert mine[-1].tolist() == [1, 1, 2, 1, 3, 2, 7, 0]
    assert common[rows["PIC"], 7] == 0  # the shared board is not modified


def _valid(unit: str) -> bool:
    return unit in {"A PAR", "A BUR", "F BRE", "F STP/SC"}


def test_validate_scenario_accepts_and_fills_powers() -> None:
    state = {
        "phase": "f1901m",
        "units": {"france": ["a par", "F BRE"]},
        "centers": {"FRANCE": ["PAR"]},
    }
    phase, tables, processed = board.validate_scenario(state, _valid, ["PAR", "BRE"], 20)
    assert phase == "F1901M" and processed == 0
    assert tables["units"]["FRANCE"] == ["A PAR", "F BRE"]
    assert tables["units"]["GERMANY"] == [] and tables["centers"]["FRANCE"] == ["PAR"]


@pytest.mark.parametrize(
    ("state", "field"),
    [
        ({"units": {}, "centers": {}}, "'phase'"),
        ({"phase": "S1901R", "units": {}, "centers": {}}, "'phase'"),
        ({"phase": "X", "units": {}, "centers": {}}, "'phase'"),
        ({"phase": "S1901M", "centers": {}}, "'units'"),
        ({"phase": "S1901M", "units": [], "centers": {}}, "'units'"),
        ({"phase": "S1901M", "units": {"GONDOR": []}, "centers": {}}, "'units'"),
        ({"phase": "S1901M", "units": {"FRANCE": ["F PAR"]}, "centers": {}}, "'units'"),
        ({"phase": "S1901M", "units": {"FRANCE": ["A PAR"], "ITALY": ["A PAR"]}, "centers": {}},
         "'units'"),
        ({"phase": "S1901M", "units": {}, "centers": {"FRANCE": ["XYZ"]}}, "'centers'"),
        ({"phase": "S1901M", "units": {}, "centers": {"FRANCE": ["PAR"], "ITALY": ["PAR"]}},
         "'centers'"),
        ({"phase": "S1901M", "units": {}, "centers": {}, "phases_processed": 20},
         "'phases_processed'"),
        ({"phase": "S1901M", "units": {}, "centers": {}, "phases_processed": True},
         "'phases_processed'"),
    ],
)  # fmt: skip
def test_validate_scenario_names_the_bad_field(state: dict, field: str) -> None:
    with pytest.raises(ScenarioError, match=field):
        board.validate_scenario(state, _valid, ["PAR", "BRE"], 20)


def test_render_view_sections_and_clean_text() -> None:
    units, centres = _position()
    facts = board.power_predicates("FRANCE", "S1902M", units, centres, ["PAR"], 2, GRAPH)
    view = {
        "power": "FRANCE",
        "phase": "S1902M",
        "phase_long": "SPRING 1902 MOVEMENT",
        "phase_index": 4,
        "max_phases": 20,
        "stage": "orders",
        "round": 1,
        "rounds": 1,
        "centres": centres,
        "units": units,
        "neutral_centres": ["BEL"],
        "legal_orders": {"A PIC": ["A PIC - PAR", "A PIC H"]},
        "builds": 0,
        "messages": [{"round": 1, "sender": "GERMANY", "recipient": "FRANCE", "text": "hi"}],
        "previous": {"phase": "W1901A", "orders": {"GERMANY": ["F KIE B"]}, "results": {}},
        "predicates": facts,
    }
    text = dt.render_view(view)
    assert text.startswith("Diplomacy (standard map). You are FRANCE. Phase S1902M")
    assert "processed phase 5 of at most 20" in text
    assert "  FRANCE    2: PAR  GAS\n" in text
    assert "  GERMANY : A BUR  F KIE\n" in text
    assert "  ITALY   : (none)\n" in text
    assert "  neutral   1: BEL\n" in text
    assert "  GERMANY : F KIE B [ok]\n" in text
    assert "  [round 1] GERMANY -> FRANCE: hi\n" in text
    assert "  A PIC: A PIC - PAR | A PIC H\n" in text
    assert "NOW: your movement orders." in text
    assert text == dt.render_view(
        view, dt.render_board(view), dt.render_orders(view["legal_orders"])
    )
    assert dt.clean_text("caf\u00e9\n\tok", 6) == "caf?\n\t"
