"""The action prompt: per-action view lines move onto the numbered legal actions."""

from __future__ import annotations

from cosplay_agents.decision.prompts import MOVED_NOTE, action_messages, annotate_options

TETRIS_VIEW = """Board
Legal placements (action: lines cleared, new holes, stack height after):
  rot0_col0: lines 0, new holes 0, height 2
  rot0_col1: lines 1, new holes 0, height 1
Stack height 0"""


def test_tetris_lines_move_onto_the_options() -> None:
    view, labels = annotate_options(TETRIS_VIEW, ["rot0_col0", "rot0_col1", "rot1_col0"])
    assert labels == [
        "rot0_col0: lines 0, new holes 0, height 2",
        "rot0_col1: lines 1, new holes 0, height 1",
        "rot1_col0",  # no line for it: the bare name
    ]
    assert view.splitlines() == [
        "Board",
        "Legal placements (action: lines cleared, new holes, stack height after):",
        MOVED_NOTE,
        "Stack height 0",
    ]


def test_candy_env_ids_are_dropped_and_the_longest_option_wins() -> None:
    view = "Swaps:\n  9 ((1,1),(2,1)) -> 3\n  10 ((1,2),(2,2)) -> 5\nLast move: none"
    _, labels = annotate_options(view, ["((1,2),(2,2))", "((1,1),(2,1))"])
    assert labels == ["((1,2),(2,2)) -> 5", "((1,1),(2,1)) -> 3"]
    _, labels = annotate_options("  up: legal\n  upper: x", ["up", "upper"])
    assert labels == ["up: legal", "upper: x"]


def test_lines_that_merely_mention_options_stay_in_the_view() -> None:
    view = "Legal moves: up, down\nup is blocked\nActions (each held 4 frames): noop, right"
    assert annotate_options(view, ["up", "down", "noop", "right"]) == (
        view,
        ["up", "down", "noop", "right"],
    )


def test_action_prompt_lists_each_fact_once() -> None:
    messages = action_messages(
        "tetris",
        summary="stack_height=0",
        intention="[BUILD] flat",
        skill_text="",
        history=[("rot0_col0", 1.0)],
        view=TETRIS_VIEW,
        options=["rot0_col0", "rot0_col1"],
    )
    user = messages[1]["content"]
    assert user.count("lines 1, new holes 0, height 1") == 1
    assert "Legal actions:\n1. rot0_col0: lines 0, new holes 0, height 2\n2. rot0_col1: " in user
    assert "Recent actions (action -> reward): rot0_col0 -> +1" in user
    assert user.index("State: stack_height=0") < user.index("Current intention: [BUILD] flat")
