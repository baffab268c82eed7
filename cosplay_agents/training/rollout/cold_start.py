"""The cold start's data: the scripted teacher's episodes, rendered as the agents' own replies.

Kept apart from the loop because it is the one step that does not learn from the run's own
play. It yields the SFT examples of every adapter: the decision adapters' from the teacher's
replies in the agent's format (plus any recorded teacher trajectories), the skill-bank
adapters' from the deterministic bank pipeline run over the same episodes, and the bank that
pipeline built, which seeds the run so its bank stages have skills from iteration 1.

The retrieval adapter needs a second teacher pass: the first plays without a bank (the bank
is built from its episodes), so it never chooses a skill. The second replays the same seeds
with that bank, and at every skill choice the teacher answers with the retriever's top pick
in the selection format, so all five adapters have cold-start data.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from cosplay_agents.baselines import make_baseline
from cosplay_agents.core.trajectory import Trajectory
from cosplay_agents.skills.bank import SkillBank
from cosplay_agents.training.optim.sft import SFTExample, examples_from_trajectories
from cosplay_agents.training.rollout.agent import training_agent
from cosplay_agents.training.rollout.bank_teacher import scripted_bank_examples
from cosplay_agents.training.rollout.episodes import (
    TeacherAgent,
    TeacherBackend,
    episode_trajectory,
    play_episodes,
    recorded_trajectories,
)
from cosplay_agents.training.run_config import CoevolveConfig

__all__ = ["ColdStartData", "cold_start_data", "teacher_seeds"]


@dataclass
class ColdStartData:
    """What the cold start trains on, and the bank it starts the run with.

    Attributes:
        examples: SFT examples of every adapter.
        bank: the scripted pipeline's bank (``None`` when the run has no skills).
        bank_trajectories: the episodes that bank was decoded from (iteration 0 of the
            bank's replay window).
    """

    examples: list[SFTExample]
    bank: SkillBank | None = None
    bank_trajectories: list[Trajectory] = field(default_factory=list)


def teacher_seeds(episodes: int) -> list[int]:
    """The teacher's episode seeds: counted down from 2**31 - 1, never a training seed."""
    return [-(1 + j) % (2**31) for j in range(episodes)]


def cold_start_data(cfg: CoevolveConfig, max_steps: int | None) -> ColdStartData:
    """Play ``cfg.sft_episodes`` scripted-teacher episodes and turn them into SFT data."""
    seeds = teacher_seeds(cfg.sft_episodes)
    trajectories = _teacher_trajectories(cfg, seeds, max_steps)
    data = ColdStartData(examples_from_trajectories(trajectories, adapters=cfg.adapters))
    if cfg.skills:
        bank_examples, data.bank, data.bank_trajectories = scripted_bank_examples(
            cfg.game,
            trajectories,
            cfg.bank_sft_episodes,
            max_steps,
            len(seeds),
            adapters=cfg.adapters,
            env_kwargs=cfg.env_kwargs,
        )
        data.examples += bank_examples
        data.examples += _retrieval_examples(cfg, seeds, max_steps, data.bank)
    return data


def _teacher(cfg: CoevolveConfig, seed: int, bank: SkillBank | None = None) -> TeacherAgent:
    """The scripted teacher answering the training agent's prompts (with ``bank``'s skills)."""
    agent = training_agent(
        TeacherBackend(cfg.adapters),
        cfg.game,
        cfg.adapters,
        name="teacher",
        bank=bank,
        max_view_chars=cfg.max_view_chars,
        max_prompt_tokens=cfg.max_prompt_tokens,  # the teacher's backend carries none
    )
    return TeacherAgent(make_baseline("scripted", cfg.game, seed), agent)


def _teacher_trajectories(
    cfg: CoevolveConfig, seeds: list[int], max_steps: int | None
) -> list[Trajectory]:
    """The teacher's episodes without a bank, then the recorded teacher trajectories."""
    episodes = play_episodes(
        cfg.game, lambda seed, k: _teacher(cfg, seed), seeds, max_steps, env_kwargs=cfg.env_kwargs
    )
    trajectories = [
        episode_trajectory(f"teacher-{e.seed}", cfg.game, e, "scripted") for e in episodes
    ]
    return trajectories + recorded_trajectories(cfg.teacher_trajectories, cfg.game)


def _retrieval_examples(
    cfg: CoevolveConfig,
    seeds: list[int],
    max_steps: int | None,
    bank: SkillBank | None,
) -> list[SFTExample]:
    """The retrieval adapter's examples: the teacher's episodes replayed with ``bank``.

    Only the skill-selection calls are kept; the action calls of this pass repeat the first
    pass's moves (the teacher is deterministic per seed) and would double the action
    adapter's data for nothing but a skill block.
    """
    if bank is None or not bank.active_skills():
        return []
    episodes = play_episodes(
        cfg.game,
        lambda seed, k: _teacher(cfg, seed, bank),
        seeds,
        max_steps,
        env_kwargs=cfg.env_kwargs,
    )
    trajectories = [
        episode_trajectory(f"teacher-bank-{e.seed}", cfg.game, e, "scripted") for e in episodes
    ]
    return examples_from_trajectories(trajectories, adapters=cfg.adapters, functions=("retrieval",))
