"""The cold start gives every adapter data, the retrieval adapter included."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

from cosplay_agents.decision.parsing import parse_choice
from cosplay_agents.training.rollout.cold_start import cold_start_data
from cosplay_agents.training.rollout.episodes import TeacherBackend
from cosplay_agents.training.run_config import CoevolveConfig


def test_teacher_backend_answers_a_selection_prompt_in_the_selection_format() -> None:
    backend = TeacherBackend()
    backend.replies = {"action": "INTENTION: x\nACTION: 2", "skill": "REASONING: x\nSKILL: 1"}
    # The format is stated in the system message; the user message only lists candidates.
    selection = [
        {"role": "system", "content": "Answer with exactly two lines:\nSKILL: <number>"},
        {"role": "user", "content": "Candidate skills:\n1. a\n2. b\n\nYour answer:"},
    ]
    action = [
        {"role": "system", "content": "End with ACTION: <number of the chosen action>"},
        {"role": "user", "content": "Legal actions:\n1. up\n2. down"},
    ]
    assert backend.chat(selection).text == "REASONING: x\nSKILL: 1"
    assert backend.chat(action).text == "INTENTION: x\nACTION: 2"


def test_cold_start_has_retrieval_examples_from_a_teacher_pass_with_the_bank(
    tmp_path: Path,
) -> None:
    cfg = CoevolveConfig("2048", tmp_path, model="tiny", sft_episodes=2)
    data = cold_start_data(cfg, 50)
    counts = Counter(e.adapter for e in data.examples)
    assert set(counts) == {
        "skill_retrieval", "action_taking", "segmentation", "contract", "curator"
    }  # fmt: skip
    # The first pass's 100 decisions (2 episodes x 50 steps) train the action adapter once:
    # the replay with the bank adds only skill choices.
    assert counts["action_taking"] == 100
    assert data.bank is not None and data.bank.active_skills()
    retrieval = [e for e in data.examples if e.adapter == "skill_retrieval"]
    assert counts["skill_retrieval"] == len(retrieval) > 0
    for example in retrieval:
        assert example.reply.endswith("\nSKILL: 1") and example.reply.startswith("REASONING: ")
        assert "Candidate skills:" in example.prompt and "SKILL: <number>" in example.messages[0][1]
        names = [line.split(". ", 1)[1] for line in example.prompt.splitlines()
                 if line[:1].isdigit() and ". " in line]  # fmt: skip
        prompt = [{"role": role, "content": text} for role, text in example.messages]
        parsed = parse_choice(example.reply, names, label="SKILL", prompt=prompt)
        assert parsed.ok and parsed.index == 0  # the retriever's top pick


def test_cold_start_without_skills_has_no_retrieval_examples(tmp_path: Path) -> None:
    cfg = CoevolveConfig("2048", tmp_path, model="tiny", sft_episodes=1, skills=False)
    data = cold_start_data(cfg, 10)
    assert {e.adapter for e in data.examples} == {"action_taking"}
    assert data.bank is None
