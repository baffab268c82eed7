"""Co-evolution of the option agent and its skill bank, and the same training without the bank.

The paper's loop (Algorithm 1) on the constrained-choice agent of
:mod:`~cosplay_agents.training.option_recipe`, from its SFT adapter. Each iteration:

1. **Rollouts**: the decision agent (``decide="option"``, the current adapter, greedy) plays
   its iteration's seeds, retrieving skills from the current bank (``with_bank``) or from none;
2. **Labels**: every state it reached is valued by the teacher, replaying its actions in a
   fresh env (the envs are deterministic given the seed), and paired with the prompt the agent
   actually read there, skill line included, and the options in the order it saw them;
3. **Bank** (``with_bank`` only): the skill-bank agent
   (:class:`~cosplay_agents.skills.pipeline.SkillBankAgent`) segments the new trajectories
   and updates the bank that the next iteration's agent retrieves from;
4. **GRPO**: updates of the action adapter on those states, each group a state's options
   rewarded by their teacher values (:func:`~cosplay_agents.training.optim.choice.
   choice_grpo_step`), one AdamW across the whole run.

The two conditions differ in the bank alone (same seeds, schedule and updates), which is the
paper's "without skill bank" ablation. Only the action adapter trains: skill selection at a
switch is the base model's reply (its adapter is not trained here), as the bank's stages
are the rules' (no LLM), so the comparison isolates what the bank's text does to the choice.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cosplay_agents.decision.agent import SkillAgent
from cosplay_agents.llm.options import read_options
from cosplay_agents.skills.bank import SkillBank
from cosplay_agents.skills.pipeline import SkillBankAgent
from cosplay_agents.training.optim.adapters import AdapterModel
from cosplay_agents.training.optim.choice import (
    ChoiceConfig,
    ChoiceExample,
    ChoiceGroup,
    choice_grpo_step,
    choice_optimizer,
)
from cosplay_agents.training.option_recipe import (
    OPTION_ADAPTER,
    OPTION_AGENT,
    RECIPE_FILE,
    OptionRecipe,
    write_run_summary,
)
from cosplay_agents.training.rollout.episodes import episode_trajectory, play_episodes
from cosplay_agents.training.rollout.teacher_values import LabelledState, collect_states
from cosplay_envs.catalog import resolve_game

__all__ = ["OptionCoevolution", "coevolve_options"]

#: The bank file beside the run's adapters (and in a checkpoint made from it).
BANK_FILE = "bank.json"


@dataclass(frozen=True)
class OptionCoevolution:
    """The schedule of one co-evolution run (each field the same in both conditions).

    Attributes:
        with_bank: retrieve skills from the co-evolving bank (False: the no-bank ablation).
        iterations: rollout, bank and GRPO rounds.
        seeds_per_iteration: the agent's episodes a round, seeds counting up from
            ``first_seed`` (disjoint from the SFT's, GRPO's and the evaluation's).
        first_seed: the first rollout seed.
        max_steps: actions per rollout episode.
        updates_per_iteration: GRPO updates a round.
        groups_per_update: states per update, drawn from the round's states.
        optim: the updates' settings (``kl_coef`` 0, as in
            :class:`~cosplay_agents.training.option_recipe.GrpoStage`, for the same reason).
        seed: seeds the draws and the agents.
    """

    with_bank: bool = True
    iterations: int = 4
    seeds_per_iteration: int = 2
    first_seed: int = 320_000
    max_steps: int = 100
    updates_per_iteration: int = 6
    groups_per_update: int = 16
    optim: ChoiceConfig = field(default_factory=lambda: ChoiceConfig(lr=1e-4, kl_coef=0.0))
    seed: int = 2


class _Replay:
    """Plays recorded actions in order: the states an episode reached, reached again."""

    name = "replay"

    def __init__(self, actions: Sequence[Any]) -> None:
        self.actions = list(actions)
        self.k = 0

    def reset(self, seed: int | None = None) -> None:
        self.k = 0

    def act(self, observation: Any, info: Mapping[str, Any]) -> Any:
        action = self.actions[self.k]
        self.k += 1
        return action


def _group(state: LabelledState, record: Any, tokenizer: Any) -> ChoiceGroup:
    """The state's group: the prompt the agent read, its options rewarded by teacher value."""
    value = dict(zip(state.valid_actions, state.values, strict=True))
    options = list(record.options)
    reading = read_options(tokenizer, record.prompt, len(options), OPTION_AGENT["readout"])
    # A GRPO group reads only the prompt and the options (the rewards carry the signal); the
    # example's target is never used, so any valid one does.
    example = ChoiceExample.one_hot(reading.input_ids, reading.label_ids, 0, reading.positions)
    return ChoiceGroup(example, tuple(float(value[name]) for name in options))


def coevolve_options(
    recipe: OptionRecipe,
    schedule: OptionCoevolution,
    sft_dir: str | Path,
    out_dir: str | Path,
    *,
    backend_for: Callable[[Path], Any],
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Run the co-evolution from the SFT adapter in ``sft_dir``; saved under ``out_dir``.

    ``backend_for(adapters_dir)`` builds a local backend serving the adapter saved in
    ``adapters_dir`` as :data:`OPTION_ADAPTER` (each round plays the round's weights).
    Writes ``out_dir/adapters``, ``out_dir/bank.json`` (with the bank) and
    ``out_dir/recipe.json`` (schedule, per-round states, bank size and update statistics).
    """
    out, sft = Path(out_dir), Path(sft_dir)
    key = resolve_game(recipe.game).key
    model = AdapterModel.from_pretrained(
        recipe.model, (OPTION_ADAPTER,), recipe.lora, dtype=recipe.dtype, seed=recipe.seed
    )
    model.load_weights(sft / "adapters")
    optimizer = choice_optimizer(model, OPTION_ADAPTER, schedule.optim)
    rng = np.random.default_rng(schedule.seed)
    bank, bank_path = SkillBank(), out / BANK_FILE
    out.mkdir(parents=True, exist_ok=True)
    bank.save(bank_path)
    current = sft / "adapters"
    rounds = []
    for it in range(schedule.iterations):
        backend = backend_for(current)
        start = schedule.first_seed + it * schedule.seeds_per_iteration
        seeds = list(range(start, start + schedule.seeds_per_iteration))

        def agent_for(seed: int, k: int, backend: Any = backend) -> SkillAgent:
            options = OPTION_AGENT | {
                "skills": "bank" if schedule.with_bank else "none",
                "use_adapters": "auto",  # the action adapter; skill selection on the base
            }
            return SkillAgent(backend, key, bank=bank_path, seed=seed, name="cosplay-option",
                              **options)  # fmt: skip

        episodes = play_episodes(key, agent_for, seeds, schedule.max_steps)
        groups, with_skill = [], 0
        for episode in episodes:
            actions = [step.action for step in episode.result.steps]
            states = collect_states(
                key, {"replay": _Replay(actions)}, seeds=[episode.seed], max_steps=len(actions)
            )
            records = episode.policy.records[: len(states)]
            with_skill += sum(1 for r in records if r.skill)
            groups += [_group(s, r, model.tokenizer) for s, r in zip(states, records, strict=True)]
        if schedule.with_bank:
            trajectories = [
                episode_trajectory(f"coevolve-{it}-{e.seed}", key, e, "cosplay-option")
                for e in episodes
            ]
            SkillBankAgent(bank).update(trajectories)
            bank.save(bank_path)
        updates = []
        for _ in range(schedule.updates_per_iteration):
            take = min(schedule.groups_per_update, len(groups))
            batch = [groups[int(i)] for i in rng.choice(len(groups), size=take, replace=False)]
            updates.append(
                choice_grpo_step(model, OPTION_ADAPTER, batch, schedule.optim, optimizer=optimizer)
            )
        current = model.save(out / "rounds" / f"iter-{it:02d}")
        close = getattr(backend, "close", None)
        if close is not None:
            close()
        returns = [float(e.trained_return()) for e in episodes]
        rounds.append({
            "seeds": seeds, "returns": returns, "states": len(groups),
            "decisions_with_skill": with_skill, "bank_skills": len(bank.active_skills()),
            "updates": updates,
        })  # fmt: skip
        reward = updates[-1]["expected_reward"] if updates else float("nan")
        log(f"round {it}: return {np.mean(returns):.1f}, {len(groups)} states, "
            f"{len(bank.active_skills())} skills, expected reward {reward:.2f}")  # fmt: skip
    model.save(out / "adapters")
    if not schedule.with_bank:
        bank_path.unlink()
    shutil.rmtree(out / "rounds", ignore_errors=True)
    summary = {
        "sft": json.loads((sft / RECIPE_FILE).read_text()),
        "recipe": asdict(recipe),
        "coevolution": asdict(schedule),
        "rounds": rounds,
    }
    return write_run_summary(out, summary)
