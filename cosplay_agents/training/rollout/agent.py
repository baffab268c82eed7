"""The decision agent as training builds it: one builder for every use in training.

Training plays the benchmark's own :class:`~cosplay_agents.decision.agent.SkillAgent`, built
in four places: the loop's rollouts and validation (over the trainer's model), the cold
start's scripted teacher, the reply-budget probe
(:func:`~cosplay_agents.training.defaults.reply_budget`) and the ablation rows (a saved run's
adapters). Their prompts must agree: SFT teaches the prompts GRPO then samples, and the
ablations score the agent that was trained. So the options that shape a prompt are set here
once, and what rightly differs between the uses (the backend, the bank and whether it is
frozen, whether adapters act, the sizes each use knows, the seed and the name in records) is
a parameter.
"""

from __future__ import annotations

from typing import Any

from cosplay_agents.core.adapters import AdapterMap
from cosplay_agents.core.chat import ChatBackend
from cosplay_agents.decision.agent import SkillAgent
from cosplay_agents.skills.bank import SkillBank

__all__ = ["TRAINING_HISTORY", "training_agent"]

#: Recent (action, reward) pairs the training agent's prompt shows: the same in rollouts, in
#: the cold start's teacher episodes and in the ablation rows, so all three see one prompt
#: shape (the decision agent's own default is 5).
TRAINING_HISTORY = 3


def training_agent(
    backend: ChatBackend,
    game: str,
    adapters: AdapterMap,
    *,
    name: str,
    bank: SkillBank | None = None,
    frozen_bank: bool = False,
    use_adapters: bool = True,
    history: int = TRAINING_HISTORY,
    max_tokens: int | None = None,
    max_view_chars: int | None = None,
    max_prompt_tokens: int | None = None,
    seed: int | None = None,
) -> SkillAgent:
    """The decision agent over ``backend`` with training's options.

    Args:
        backend: where the agent's calls go: the trainer's model, the rollout server, or a
            :class:`~cosplay_agents.training.rollout.episodes.TeacherBackend`.
        game: the game key.
        adapters: which adapter serves each function.
        name: the agent's name in records (``"cosplay-train"``, ``"teacher"``...).
        bank: the skill bank; ``None`` plays without skills.
        frozen_bank: take a frozen copy of ``bank`` once (an ablation row scoring a saved
            bank) instead of reading the live bank at every reset (the co-evolving one).
        use_adapters: whether the calls name their adapters; ``False`` asks the base model
            (an ablation row without a checkpoint).
        history: recent (action, reward) pairs in the prompt (the reply-budget probe, which
            measures replies only, shows none).
        max_tokens: completion budget of each call (``None``: the agent's default; a
            teacher's reply is rendered, not sampled, so the teachers leave it).
        max_view_chars: how much of the env's text view a prompt shows (``None``: the
            agent's default).
        max_prompt_tokens: the prompt budget (``None``: the backend's own, as the trainer's
            backends carry the run's).
        seed: base seed of sampling.
    """
    sizes = {"max_tokens": max_tokens, "max_view_chars": max_view_chars}
    given: dict[str, Any] = {option: value for option, value in sizes.items() if value is not None}
    return SkillAgent(
        backend,
        game,
        bank=bank,
        skills=_skill_mode(bank, frozen_bank),
        use_adapters=use_adapters,
        adapters=adapters,
        history=history,
        max_prompt_tokens=max_prompt_tokens,
        seed=seed,
        name=name,
        **given,
    )


def _skill_mode(bank: SkillBank | None, frozen: bool) -> str:
    """The agent's skill mode: none without a bank, else a frozen copy or the live bank."""
    if bank is None:
        return "none"
    return "fixed" if frozen else "bank"
