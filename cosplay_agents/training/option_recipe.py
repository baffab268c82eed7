"""Constrained-choice training of the action adapter: labelled states, SFT, and its evaluation.

The recipe of issue 29, in the order it runs:

1. **States and labels** (:func:`label_states`): episodes of the random and the scripted
   policy (each reaching its own kind of board), every state labelled with the teacher's
   value of every legal action (:mod:`~cosplay_agents.training.rollout.teacher_values`;
   no LLM).
2. **Examples** (:func:`option_examples`): each state shown exactly as the decision agent
   shows it with ``decide="option"`` (:func:`~cosplay_agents.decision.options.option_prompt`:
   the state summary, the rules' intention, one option per distinct effect, in an order
   shuffled per example), with a soft target over the options, ``softmax(value / T)`` of the
   action each option plays, so an option the teacher values nearly as much as the best is
   not taught as wrong.
3. **SFT** (:func:`train_option_adapter`): cross-entropy of the model's option distribution
   against those targets, on the decision agent's ``action`` adapter
   (:func:`~cosplay_agents.training.optim.choice.train_choice_sft`), saved with the run's
   settings beside it.
4. **Evaluation** (:func:`play_option_agent`): whole episodes of the decision agent with
   ``decide="option"`` over the local backend, base model or trained adapter, greedy.
5. **Shipping** (:func:`write_option_checkpoint`): the adapter, the options the agent was
   measured with and the provenance, as a checkpoint an agent loads by name
   (:mod:`cosplay_agents.decision.checkpoints`).

Nothing here downloads: ``model`` is ``"smollm2"`` (the embedded SmolLM2-135M-Instruct), a
local folder, or ``"tiny"`` for tests.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cosplay_agents.baselines import make_baseline
from cosplay_agents.core.adapters import DEFAULT_ADAPTERS
from cosplay_agents.core.atomic import write_text_atomic
from cosplay_agents.decision.agent import SkillAgent
from cosplay_agents.decision.checkpoints import AgentCheckpoint, write_checkpoint
from cosplay_agents.decision.options import option_prompt
from cosplay_agents.decision.state import rule_intention, summarize
from cosplay_agents.llm.options import read_options
from cosplay_agents.training.optim.adapters import AdapterModel, LoraSettings
from cosplay_agents.training.optim.choice import (
    ChoiceConfig,
    ChoiceExample,
    ChoiceGroup,
    choice_grpo_step,
    choice_optimizer,
    train_choice_sft,
)
from cosplay_agents.training.rollout.episodes import play_episodes
from cosplay_agents.training.rollout.teacher_values import LabelledState, collect_states
from cosplay_envs.catalog import resolve_game

__all__ = [
    "OPTION_ADAPTER",
    "GrpoStage",
    "OptionRecipe",
    "grpo_option_adapter",
    "label_states",
    "option_examples",
    "option_groups",
    "play_option_agent",
    "train_option_adapter",
    "write_option_checkpoint",
    "write_run_summary",
]

#: The adapter the decision agent asks for its action (the paper's ``action_taking``).
OPTION_ADAPTER: str = DEFAULT_ADAPTERS.adapter_for("action") or "action_taking"

#: The file beside the saved adapters that says how they were trained.
RECIPE_FILE = "recipe.json"

#: How the option agent plays, in training, evaluation and from a checkpoint: its pick among
#: the options, each scored at the end of its own line (the letter readout did not learn
#: Tetris: docs/training.md), greedy, with the trained action adapter and no skill bank.
OPTION_AGENT: dict[str, Any] = {
    "decide": "option",
    "readout": "line",
    "skills": "none",
    "temperature": 0.0,
    "use_adapters": True,
}


@dataclass(frozen=True)
class OptionRecipe:
    """What one constrained-choice training run depends on (written beside its adapters).

    Attributes:
        game: a game with teacher values (``tetris`` or ``2048``; any alias).
        model: ``"smollm2"`` (embedded), a local Hugging Face folder, or ``"tiny"``.
        sources: the policies whose play gives the training states (``random``, ``scripted``).
        train_seeds: one behaviour episode per source and seed; disjoint from evaluation seeds.
        max_steps: actions per behaviour episode.
        target_temperature: ``T`` of the soft targets ``softmax(value / T)`` over the options
            (in the teacher's value units; small values approach the teacher's one-hot pick).
        sft: the optimiser settings of the SFT.
        lora: the adapter's LoRA settings: the last 10 of SmolLM2's 30 layers by default,
            which makes an SFT example ~2.5x cheaper than adapting every layer (0.38-0.42 s
            against 0.96 s at ~210 prompt tokens, bf16, two threads; measured by
            ``benchmarks/choice_sft_speed.py --top-layers``).
        dtype: the weights' dtype while training (``bfloat16`` where the CPU has it).
        seed: seeds the options' shuffle and the adapter's initialisation.
    """

    game: str = "tetris"
    model: str = "smollm2"
    sources: tuple[str, ...] = ("random", "scripted")
    train_seeds: tuple[int, ...] = tuple(range(300_000, 300_016))
    max_steps: int = 100
    target_temperature: float = 2.0
    sft: ChoiceConfig = field(default_factory=lambda: ChoiceConfig(epochs=1, batch_size=8))
    lora: LoraSettings = field(default_factory=lambda: LoraSettings(top_layers=10))
    dtype: str = "bfloat16"
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "game", resolve_game(self.game).key)
        if not self.sources or not self.train_seeds:
            raise ValueError("sources and train_seeds must each name at least one")
        if self.target_temperature <= 0 or not math.isfinite(self.target_temperature):
            raise ValueError(f"target_temperature must be > 0, got {self.target_temperature}")


@dataclass(frozen=True)
class GrpoStage:
    """GRPO after the SFT, on the states the SFT model reaches itself.

    Attributes:
        seeds: one episode of the SFT model per seed (greedy); disjoint from evaluation
            seeds and from the SFT's training seeds.
        max_steps: actions per such episode.
        steps: GRPO updates.
        groups_per_step: states per update, drawn without replacement per pass.
        optim: the update's settings. ``kl_coef`` is 0: the reference a step can form is the
            base model (every adapter off), which picks the first option whatever it says,
            and a KL to it would pull the policy back to the habit the SFT removed.
        seed: seeds the draw of the states and the options' shuffle.
    """

    seeds: tuple[int, ...] = tuple(range(310_000, 310_008))
    max_steps: int = 100
    steps: int = 24
    groups_per_step: int = 16
    optim: ChoiceConfig = field(default_factory=lambda: ChoiceConfig(lr=1e-4, kl_coef=0.0))
    seed: int = 1


def write_run_summary(out: Path, summary: dict[str, Any]) -> dict[str, Any]:
    """Write a training run's ``recipe.json`` atomically; its content as JSON reads it back."""
    text = json.dumps(summary, indent=1, sort_keys=True)
    write_text_atomic(out / RECIPE_FILE, text)
    return json.loads(text)


def label_states(recipe: OptionRecipe) -> list[LabelledState]:
    """Every state of the sources' episodes, each legal action valued by the teacher."""
    policies = {name: make_baseline(name, recipe.game, seed=recipe.seed) for name in recipe.sources}
    return collect_states(
        recipe.game, policies, seeds=recipe.train_seeds, max_steps=recipe.max_steps
    )


def _episodes(states: Sequence[LabelledState]) -> list[list[LabelledState]]:
    """The states grouped by episode (source, seed), each in step order."""
    groups: dict[tuple[str, int], list[LabelledState]] = {}
    for state in states:
        groups.setdefault((state.source, state.seed), []).append(state)
    return [sorted(group, key=lambda s: s.step) for group in groups.values()]


def _soft_target(values: Sequence[float], temperature: float) -> tuple[float, ...]:
    """``softmax(values / temperature)``, summing to 1 to float precision."""
    scaled = np.asarray(values, dtype=np.float64) / temperature
    weights = np.exp(scaled - scaled.max())
    return tuple(float(w) for w in weights / weights.sum())


def option_examples(
    states: Sequence[LabelledState], tokenizer: Any, *, temperature: float, seed: int
) -> list[ChoiceExample]:
    """The states as the decision agent's option prompts, with soft teacher targets.

    The agent's state summary follows the episode (each state's summary reads the previous
    one), so the states of an episode must all be there, in order, as
    :func:`~cosplay_agents.training.rollout.teacher_values.collect_states` records them with
    ``every=1``. The options' order comes from one generator seeded by ``seed``.
    """
    return [example for example, _ in _prompts(states, tokenizer, temperature, seed)]


def _prompts(
    states: Sequence[LabelledState], tokenizer: Any, temperature: float, seed: int
) -> Iterator[tuple[ChoiceExample, tuple[float, ...]]]:
    """Each state's example and option values, the summaries following each episode."""
    rng = np.random.default_rng(seed)
    for episode in _episodes(states):
        summary = None
        for state in episode:
            predicates = dict(state.predicates or {})
            summary = summarize(state.game, predicates, summary, score=state.score)
            intention = rule_intention(state.game, predicates)
            yield _example(state, summary.text, intention, rng, tokenizer, temperature)


def _example(
    state: LabelledState,
    summary: str,
    intention: str,
    rng: np.random.Generator,
    tokenizer: Any,
    temperature: float,
) -> tuple[ChoiceExample, tuple[float, ...]]:
    """One state's option prompt (tokenised as the local backend does) and its soft target.

    Also returns the teacher's value of each option, in the prompt's order.
    """
    if not state.action_ids:
        raise ValueError(f"state {state.source}/{state.seed}/{state.step} has no action ids")
    mask = np.zeros(max(state.action_ids) + 1, dtype=np.int8)
    mask[list(state.action_ids)] = 1
    info = {"valid_actions": list(state.valid_actions), "action_effects": state.action_effects}
    messages, options = option_prompt(
        state.game, {"action_mask": mask}, info, rng, summary=summary, intention=intention
    )
    value = dict(zip(state.valid_actions, state.values, strict=True))
    values = tuple(float(value[name]) for name in options.names)
    # Read as LocalBackend.choose_option reads it.
    reading = read_options(tokenizer, messages, len(options), OPTION_AGENT["readout"])
    return ChoiceExample.from_reading(reading, _soft_target(values, temperature)), values


def option_groups(
    states: Sequence[LabelledState], tokenizer: Any, *, seed: int
) -> list[ChoiceGroup]:
    """The states as GRPO groups: each state's options, each rewarded by its teacher value.

    The prompts are exactly :func:`option_examples`' (same summaries, same shuffle for the
    same ``seed``); a group's reward of an option is the value of the action it plays.
    """
    return [
        ChoiceGroup(example, values) for example, values in _prompts(states, tokenizer, 1.0, seed)
    ]


def train_option_adapter(
    recipe: OptionRecipe,
    out_dir: str | Path,
    states: Sequence[LabelledState] | None = None,
) -> dict[str, Any]:
    """Label (unless ``states`` are given), build examples, run the SFT, save the adapter.

    Writes ``out_dir/adapters`` (:meth:`AdapterModel.save`, atomic) and
    ``out_dir/recipe.json`` (the recipe, the example count and the loss curve); returns the
    latter's content.
    """
    out = Path(out_dir)
    states = list(states) if states is not None else label_states(recipe)
    model = AdapterModel.from_pretrained(
        recipe.model, (OPTION_ADAPTER,), recipe.lora, dtype=recipe.dtype, seed=recipe.seed
    )
    examples = option_examples(
        states, model.tokenizer, temperature=recipe.target_temperature, seed=recipe.seed
    )
    losses = train_choice_sft(model, OPTION_ADAPTER, examples, recipe.sft)
    model.save(out / "adapters")
    summary = {
        "recipe": asdict(recipe),
        "states": len(states),
        "examples": len(examples),
        "prompt_tokens_mean": float(np.mean([len(e.input_ids) for e in examples])),
        "options_mean": float(np.mean([len(e.label_ids) for e in examples])),
        "sft_loss": losses,
    }
    return write_run_summary(out, summary)


def play_option_agent(
    backend: Any,
    game: str,
    seeds: Iterable[int],
    max_steps: int,
    *,
    trained: bool = False,
) -> list[dict[str, Any]]:
    """Whole episodes of the decision agent choosing among options (greedy, no skill bank).

    ``trained`` asks the backend for :data:`OPTION_ADAPTER` (it must serve it); otherwise the
    base model plays. Returns, per seed, the episode's return, its length, the agent's
    counters (decisions, fallbacks: an option choice cannot fall back, and this shows it) and
    where its picks fell in the shown list (``picks``, of ``options`` each).
    """
    key = resolve_game(game).key
    use_adapters = trained

    def agent_for(seed: int, k: int) -> SkillAgent:
        options = OPTION_AGENT | {"use_adapters": use_adapters}
        return SkillAgent(backend, key, seed=seed, name="cosplay-option", **options)

    rows = []
    for episode in play_episodes(key, agent_for, list(seeds), max_steps):
        agent = episode.policy
        rows.append(
            {
                "seed": episode.seed,
                "return": float(episode.trained_return()),
                "steps": len(episode.result.steps),
                "decisions": agent.counts["decisions"],
                "fallbacks": agent.counts["fallbacks"],
                "picks": [record.options.index(record.action_text) for record in agent.records],
                "options": [len(record.options) for record in agent.records],
            }
        )
    return rows


def write_option_checkpoint(
    folder: str | Path,
    run_dir: str | Path,
    *,
    base_model: str,
    provenance: dict[str, Any],
) -> AgentCheckpoint:
    """Ship the adapter a run saved under ``run_dir`` (and its bank, if any) as a checkpoint.

    ``run_dir`` is what :func:`train_option_adapter`, :func:`grpo_option_adapter` or
    :func:`~cosplay_agents.training.option_coevolve.coevolve_options` wrote; with a
    ``bank.json`` there the agent retrieves from it (skill selection on the base model, whose
    adapter is not trained). ``base_model`` is the backend spec the adapter belongs to
    (``"smollm2"``, or ``"local:PATH"`` for the folder the recipe's ``model`` names);
    ``provenance`` (the command, the seeds, the measured scores) is stored with the run's
    own summary.
    """
    run = Path(run_dir)
    summary = json.loads((run / RECIPE_FILE).read_text())
    recipe = summary["recipe"]
    bank = run / "bank.json"
    agent = OPTION_AGENT | ({"skills": "bank", "use_adapters": "auto"} if bank.is_file() else {})
    return write_checkpoint(
        folder,
        game=recipe["game"],
        base_model=base_model,
        adapters={OPTION_ADAPTER: run / "adapters" / OPTION_ADAPTER},
        agent_options=agent,
        backend_options={"dtype": recipe["dtype"]},
        provenance={**provenance, "recipe": summary},
        bank=bank if bank.is_file() else None,
    )


def grpo_option_adapter(
    recipe: OptionRecipe,
    stage: GrpoStage,
    sft_dir: str | Path,
    out_dir: str | Path,
    *,
    backend: Any,
) -> dict[str, Any]:
    """GRPO of the SFT adapter in ``sft_dir`` on its own play; saved under ``out_dir``.

    ``backend`` is a local backend serving the SFT adapter as :data:`OPTION_ADAPTER`: it plays
    the stage's seeds (whole episodes, greedy) and every state reached is valued by the
    teacher (:func:`~cosplay_agents.training.rollout.teacher_values.collect_states`). Each
    update takes ``groups_per_step`` of those states, the group of a state being its options
    rewarded by their values (:func:`option_groups`), and one AdamW carries its moments
    across the updates. Writes ``out_dir/adapters`` and ``out_dir/recipe.json`` (the SFT's
    summary, the stage, the state count and each update's statistics); returns the latter.
    """
    out, sft = Path(out_dir), Path(sft_dir)
    key = resolve_game(recipe.game).key
    player = SkillAgent(backend, key, seed=stage.seed, name="cosplay-option", **OPTION_AGENT)
    states = collect_states(key, {"sft": player}, seeds=stage.seeds, max_steps=stage.max_steps)
    model = AdapterModel.from_pretrained(
        recipe.model, (OPTION_ADAPTER,), recipe.lora, dtype=recipe.dtype, seed=recipe.seed
    )
    model.load_weights(sft / "adapters")
    groups = option_groups(states, model.tokenizer, seed=stage.seed)
    rng = np.random.default_rng(stage.seed)
    optimizer = choice_optimizer(model, OPTION_ADAPTER, stage.optim)
    order: list[int] = []
    updates = []
    for _ in range(stage.steps):
        if len(order) < stage.groups_per_step:
            order += [int(i) for i in rng.permutation(len(groups))]
        batch, order = order[: stage.groups_per_step], order[stage.groups_per_step :]
        updates.append(
            choice_grpo_step(
                model, OPTION_ADAPTER, [groups[i] for i in batch], stage.optim, optimizer=optimizer
            )
        )
    model.save(out / "adapters")
    summary = {
        "sft": json.loads((sft / RECIPE_FILE).read_text()),
        "recipe": asdict(recipe),
        "grpo": asdict(stage),
        "states": len(states),
        "updates": updates,
    }
    return write_run_summary(out, summary)
