"""Training builds its decision agent in one place, so rollouts, teacher and ablations agree."""

from __future__ import annotations

from pathlib import Path

from cosplay_agents.core.adapters import DEFAULT_ADAPTERS
from cosplay_agents.decision.agent import SkillAgent
from cosplay_agents.skills.bank import SkillBank
from cosplay_agents.training.rollout.agent import TRAINING_HISTORY, training_agent
from cosplay_agents.training.rollout.cold_start import _teacher
from cosplay_agents.training.rollout.episodes import TeacherBackend
from cosplay_agents.training.run_config import CoevolveConfig


def test_the_builder_sets_the_training_history_and_the_skill_mode_from_the_bank() -> None:
    backend, bank = TeacherBackend(), SkillBank(game="2048")
    live = training_agent(backend, "2048", DEFAULT_ADAPTERS, name="cosplay-train", bank=bank)
    frozen = training_agent(
        backend, "2048", DEFAULT_ADAPTERS, name="cosplay", bank=bank, frozen_bank=True
    )
    none = training_agent(backend, "2048", DEFAULT_ADAPTERS, name="teacher", history=0)
    assert TRAINING_HISTORY == 3 and live.history_len == frozen.history_len == 3
    assert (live.skills_mode, frozen.skills_mode, none.skills_mode) == ("bank", "fixed", "none")
    assert none.history_len == 0 and live.use_adapters is True and live.name == "cosplay-train"


def test_sizes_left_unset_are_the_decision_agents_own_defaults() -> None:
    backend = TeacherBackend()
    built = training_agent(backend, "2048", DEFAULT_ADAPTERS, name="teacher")
    plain = SkillAgent(backend, "2048")
    assert (built.max_tokens, built.max_view_chars) == (plain.max_tokens, plain.max_view_chars)
    assert built.budget is None  # the teacher's backend carries no prompt budget
    sized = training_agent(
        backend, "2048", DEFAULT_ADAPTERS, name="teacher", max_tokens=24, max_view_chars=900,
        max_prompt_tokens=1536, seed=4,
    )  # fmt: skip
    assert (sized.max_tokens, sized.max_view_chars, sized._seed) == (24, 900, 4)
    assert sized.budget is not None and sized.budget.limit == 1536


def test_the_cold_start_teacher_is_the_training_agent(tmp_path: Path) -> None:
    cfg = CoevolveConfig("2048", tmp_path, max_view_chars=700)
    teacher = _teacher(cfg, seed=3)
    assert teacher.agent.history_len == TRAINING_HISTORY and teacher.agent.name == "teacher"
    assert teacher.agent.max_view_chars == 700 and teacher.agent.skills_mode == "none"
    budget = teacher.agent.budget  # the run's prompt budget, passed to the teacher explicitly
    assert budget is not None and budget.limit == cfg.max_prompt_tokens == 1536
