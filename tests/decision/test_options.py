"""The option prompt: merged identical effects, a seeded shuffle, the exact text."""

from __future__ import annotations

import numpy as np
import pytest

from cosplay_agents.decision.options import (
    NAMED_ACTIONS,
    OPTION_SYSTEM,
    build_options,
    effect_columns,
    option_messages,
)

EFFECTS = {
    "rot0 col0": {"lines": 0, "new_holes": 1, "height": 4},
    "rot0 col1": {"lines": 0, "new_holes": 0, "height": 4},
    "rot1 col0": {"lines": 0, "new_holes": 1, "height": 4},
    "rot1 col1": {"lines": 1, "new_holes": 0, "height": 3},
}
NAMES = list(EFFECTS)
IDS = [0, 1, 10, 11]


def test_identical_effects_merge_into_one_option_played_by_the_first() -> None:
    options = build_options(NAMES, IDS, EFFECTS, rng=None)
    assert options.labels == ("A", "B", "C")
    assert options.names == ("rot0 col0", "rot0 col1", "rot1 col1")
    assert options.actions == (0, 1, 11)
    assert options.members == (("rot0 col0", "rot1 col0"), ("rot0 col1",), ("rot1 col1",))
    assert options.index_of("rot1 col0") == 0
    with pytest.raises(KeyError, match="rot9"):
        options.index_of("rot9 col9")


def test_the_shuffle_is_the_generator_s_and_only_the_generator_s() -> None:
    many = {f"a{k}": {"v": k} for k in range(12)}
    names, ids = list(many), list(range(12))
    first = build_options(names, ids, many, np.random.default_rng(7))
    again = build_options(names, ids, many, np.random.default_rng(7))
    other = build_options(names, ids, many, np.random.default_rng(8))
    assert first == again
    assert first.actions != other.actions
    assert sorted(first.actions) == ids  # a permutation: every action is offered once


def test_without_effects_every_action_is_an_option_named_as_the_env_names_it() -> None:
    options = build_options(["up", "left"], [0, 3], None, rng=None)
    assert options.names == ("up", "left") and options.effects == (None, None)
    text = option_messages("2048", options)[1]["content"]
    assert text.endswith("Options:\nA: up\nB: left")


def test_the_prompt_text_is_exact() -> None:
    options = build_options(NAMES, IDS, EFFECTS, rng=None)
    messages = option_messages(
        "tetris",
        options,
        summary="score=7 | stack_height=4 | holes=0 | surface=flat\nchanged: holes: 1->0",
        intention="[SETUP] keep it flat",
    )
    assert messages[0] == {"role": "system", "content": OPTION_SYSTEM}
    assert messages[1]["content"] == (
        "Game: tetris.\n"
        "State: score=7 | stack_height=4 | holes=0\n"
        "Intention: [SETUP] keep it flat\n"
        "Options (lines, new holes, height):\n"
        "A: 0, 1, 4\n"
        "B: 0, 0, 4\n"
        "C: 1, 0, 3"
    )


def test_effect_columns_are_shared_keys_or_none() -> None:
    assert effect_columns([{"merges": 2, "score": 8}, {"merges": 0, "score": 0}]) == (
        "merges",
        "score",
    )
    assert effect_columns([{"merges": 2}, None]) is None
    assert effect_columns([{"merges": 2}, {"score": 2}]) is None
    assert effect_columns([]) is None


def test_bad_input_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match="at least one legal action"):
        build_options([], [], None, rng=None)
    with pytest.raises(ValueError, match="differ in length"):
        build_options(["a", "b"], [0], None, rng=None)
    with pytest.raises(ValueError, match="more than the 52 labels"):
        build_options([f"a{k}" for k in range(53)], list(range(53)), None, rng=None)


def test_named_games_keep_every_action_and_show_its_name() -> None:
    effects = {"up": {"merges": 1, "score": 4}, "left": {"merges": 1, "score": 4}}
    merged = build_options(["up", "left"], [0, 3], effects, rng=None)
    named = build_options(["up", "left"], [0, 3], effects, rng=None, named=True)
    assert merged.names == ("up",) and merged.members == (("up", "left"),)
    assert named.names == ("up", "left") and named.named
    text = option_messages("2048", named)[1]["content"]
    assert text.endswith("Options (move; merges, score):\nA: up; 1, 4\nB: left; 1, 4")
    assert "2048" in NAMED_ACTIONS and "tetris" not in NAMED_ACTIONS
