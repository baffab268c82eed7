"""Switching rules of the decision agent on scripted situations."""

from __future__ import annotations

import pytest

from benchmarks.skill_banks import skill
from cosplay_agents.decision.conditions import SkillContext, evaluate, signed_holds
from cosplay_agents.decision.switching import SkillTracker, SwitchConfig


def test_no_active_skill_means_switch() -> None:
    assert SkillTracker().switch_reason({"x": 1}) == "none"


def test_duration_limit_uses_slack_and_minimum() -> None:
    tracker = SkillTracker(SwitchConfig(duration_slack=3, min_duration=5, no_progress_steps=99))
    tracker.start(skill("S1", "a", "s", duration=4), {"n": 0}, "BUILD")
    assert tracker.limit == 7
    for _ in range(6):
        tracker.record_step(1.0, {"n": 0})
        assert tracker.switch_reason({"n": 0}, "BUILD") is None
    tracker.record_step(1.0, {"n": 0})
    assert tracker.switch_reason({"n": 0}, "BUILD") == "duration"
    short = SkillTracker(SwitchConfig(duration_slack=0, min_duration=5))
    short.start(skill("S2", "b", "s", duration=1), {}, "")
    assert short.limit == 5


def test_no_progress_counts_steps_without_reward_or_new_effect() -> None:
    tracker = SkillTracker(SwitchConfig(no_progress_steps=3))
    tracker.start(skill("S1", "a", "s", add=("done",), duration=50), {"done": False}, "")
    tracker.record_step(0.0, {"done": False})
    tracker.record_step(-1.0, {"done": False})
    assert tracker.switch_reason({"done": False}) is None
    tracker.record_step(2.0, {"done": False})  # a positive reward is progress: reset
    tracker.record_step(0.0, {"done": False})
    tracker.record_step(0.0, {"done": False})
    assert tracker.stale_steps == 2
    tracker.record_step(0.0, {"done": False})
    assert tracker.switch_reason({"done": False}) == "no_progress"


def test_success_by_contract_needs_min_steps() -> None:
    tracker = SkillTracker(SwitchConfig(success_min_steps=2))
    tracker.start(skill("S1", "a", "s", add=("lines:up",), delete=("danger",)), {
        "lines": 0, "danger": True}, "CLEAR")  # fmt: skip
    after = {"lines": 1, "danger": False}
    tracker.record_step(1.0, after)
    assert tracker.switch_reason(after, "CLEAR") is None  # one step only
    tracker.record_step(0.0, after)
    assert tracker.switch_reason(after, "CLEAR") == "success"
    assert tracker.satisfied == ("+lines:up", "-danger")


def test_success_criteria_strings_override_contract() -> None:
    tracker = SkillTracker(SwitchConfig(success_min_steps=0))
    tracker.start(skill("S1", "a", "s", add=("x",), success=("score>=10",)), {"score": 0}, "")
    assert tracker.switch_reason({"score": 9, "x": True}) is None
    assert tracker.switch_reason({"score": 10}) == "success"


def test_abort_criteria_fire() -> None:
    tracker = SkillTracker()
    s = skill("S1", "a", "s", abort=("precondition lost: has_holes", "stack_height>14"))
    tracker.start(s, {"has_holes": True, "stack_height": 3}, "DEFEND")
    assert tracker.switch_reason({"has_holes": True, "stack_height": 3}, "DEFEND") is None
    assert tracker.switch_reason({"has_holes": False, "stack_height": 3}, "DEFEND") == "abort"
    assert tracker.switch_reason({"has_holes": True, "stack_height": 15}, "DEFEND") == "abort"


def test_abort_no_contract_effect_after_n_steps() -> None:
    tracker = SkillTracker(SwitchConfig(no_progress_steps=99))
    s = skill(
        "S1", "a", "s", add=("goal",), abort=("no contract effect after 2 steps",), duration=20
    )
    tracker.start(s, {"goal": False}, "")
    tracker.record_step(1.0, {"goal": False})
    assert tracker.switch_reason({"goal": False}) is None
    tracker.record_step(1.0, {"goal": False})
    assert tracker.switch_reason({"goal": False}) == "abort"


def test_sharp_intention_change() -> None:
    tracker = SkillTracker(SwitchConfig(intention_change_steps=2, no_progress_steps=99))
    tracker.start(skill("S1", "a", "s", duration=50), {}, "BUILD")
    tracker.note_intention("CLEAR")
    assert tracker.switch_reason({}, "CLEAR") is None  # one off-tag decision is noise
    tracker.note_intention("CLEAR")
    assert tracker.switch_reason({}, "CLEAR") == "intention"
    tracker.start(skill("S1", "a", "s", duration=50), {}, "BUILD")
    tracker.note_intention("SURVIVE")  # urgent tags switch at once
    assert tracker.switch_reason({}, "SURVIVE") == "intention"
    tracker.start(skill("S1", "a", "s", duration=50), {}, "BUILD")
    tracker.note_intention("CLEAR")
    tracker.note_intention("BUILD")  # back on tag: the count restarts
    tracker.note_intention("CLEAR")
    assert tracker.switch_reason({}, "CLEAR") is None


def test_check_order_success_before_duration() -> None:
    tracker = SkillTracker(SwitchConfig(duration_slack=0, min_duration=1, success_min_steps=1))
    tracker.start(skill("S1", "a", "s", add=("x",), duration=1), {"x": False}, "")
    tracker.record_step(0.0, {"x": True})
    assert tracker.switch_reason({"x": True}) == "success"


def test_progress_report() -> None:
    tracker = SkillTracker()
    s = skill("S1", "a", "s", add=("x",), delete=("y",), duration=4, plan=("p1", "p2"))
    tracker.start(s, {"x": False, "y": True}, "")
    tracker.record_step(0.0, {"x": True, "y": True})
    tracker.record_step(0.0, {"x": True, "y": True})
    got = tracker.progress({"x": True, "y": True})
    assert got == {"steps": 2, "limit": 7, "plan_step": 1, "done": ["+x"], "pending": ["-y"]}


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="no_progress_steps"):
        SwitchConfig(no_progress_steps=0)


@pytest.mark.parametrize(
    ("condition", "state", "expected"),
    [
        ("holes<3", {"holes": 2}, True),
        ("holes<3", {"holes": 3}, False),
        ("holes>=3", {"holes": 3}, True),
        ("phase=vote", {"phase": "vote"}, True),
        ("phase!=vote", {"phase": "vote"}, False),
        ("not game_over", {"game_over": False}, True),
        ("!game_over", {"game_over": True}, False),
        ("game_over", {}, None),
        ("keep the stack low", {"x": 1}, None),
        ("holes<3", {"holes": "many"}, None),
        ("not phase=vote", {"phase": "quest"}, True),
    ],
)
def test_evaluate_conditions(condition: str, state: dict, expected: bool | None) -> None:
    assert evaluate(condition, state) is expected


def test_trends_and_signed_literals() -> None:
    ctx = SkillContext({"score": 4, "danger": True})
    assert evaluate("score rises", {"score": 5}, ctx) is True
    assert evaluate("score falls", {"score": 5}, ctx) is False
    assert signed_holds("+score:up", {"score": 4}, {"score": 5})
    assert not signed_holds("+score:up", {"score": 4}, {"score": 4})
    assert signed_holds("-danger", {"danger": True}, {"danger": False})
    assert not signed_holds("+danger", {"danger": True}, {"danger": True})  # held already
    assert signed_holds("+phase=vote", {"phase": "talk"}, {"phase": "vote"})
