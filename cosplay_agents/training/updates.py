"""What one co-evolution iteration updates: GRPO on the decision adapters and the bank.

Split from :mod:`cosplay_agents.training.loop` (which owns the run's state, schedule and
checkpoints) so each update reads as a function of what it uses: the trainer, the run's
config, this iteration's episodes and the bank.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from cosplay_agents.core.adapters import BANK_FUNCTIONS
from cosplay_agents.core.chat import ChatBackend
from cosplay_agents.core.seeding import derive_seed
from cosplay_agents.core.trajectory import Trajectory, read_mcap
from cosplay_agents.harness.games import GAMES
from cosplay_agents.harness.run.episode import make_env
from cosplay_agents.skills.bank import SkillBank
from cosplay_agents.skills.pipeline import SkillBankAgent
from cosplay_agents.training.credit.bank_rewards import score_group
from cosplay_agents.training.credit.groups import (
    GroupConfig,
    GroupReport,
    RecordedEpisode,
    state_groups,
)
from cosplay_agents.training.credit.rewards import ActionTakingWeights
from cosplay_agents.training.credit.seat_groups import SeatGroupConfig, seat_groups
from cosplay_agents.training.credit.selection_groups import selection_groups
from cosplay_agents.training.optim.grpo import GRPOTrainer, Sample
from cosplay_agents.training.rollout.chat import BankSampler
from cosplay_agents.training.rollout.episodes import Episode
from cosplay_agents.training.run_config import CoevolveConfig

__all__ = ["bank_update", "by_adapter", "decision_updates", "replay_window", "rollout_dir"]


def rollout_dir(root: Path, iteration: int) -> Path:
    """Where an iteration's trajectories are written (iteration 0: the cold start's)."""
    return root / f"iter-{iteration:04d}"


def replay_window(root: Path, iteration: int, window: int) -> list[Trajectory]:
    """The trajectories of the ``window - 1`` iterations before ``iteration``, oldest first.

    A bank update decodes these with the current iteration's own, so evidence gathered under
    an earlier bank is re-segmented with the improved one (eq. 5's accumulated data), while
    the window keeps the cost of an update flat; evidence older than the window stays in the
    bank as it was decoded. They are read from disk, so a resumed run sees the same window.
    """
    out: list[Trajectory] = []
    for earlier in range(max(0, iteration - window + 1), iteration):
        folder = rollout_dir(root, earlier)
        if folder.is_dir():
            out += [read_mcap(p) for p in sorted(folder.glob("*.mcap"))]
    return out


def by_adapter(samples: Sequence[Sample]) -> dict[str, list[Sample]]:
    """Samples grouped by adapter name (one GRPO update per name)."""
    out: dict[str, list[Sample]] = {}
    for sample in samples:
        out.setdefault(sample.adapter, []).append(sample)
    return out


def decision_updates(
    trainer: GRPOTrainer,
    cfg: CoevolveConfig,
    eps: list[Episode],
    it: int,
    bank: SkillBank | None,
    weights: ActionTakingWeights,
    max_steps: int | None,
) -> tuple[dict[str, Any], GroupReport | None, GroupReport | None]:
    """One GRPO step per decision adapter, on same-prompt groups of this iteration's states.

    Returns the per-adapter step stats and the action and skill-selection group reports
    (``None`` where that adapter does not train).
    """
    contracts = (
        {} if bank is None else {s.skill_id: s.contract.literals() for s in bank.active_skills()}
    )
    samples: list[Sample] = []
    actions = selections = None
    if cfg.adapters.action is not None:
        samples, actions = _action_groups(trainer, cfg, eps, it, contracts, weights, max_steps)
    if cfg.adapters.retrieval is not None and bank is not None:
        recorded, finals = [], []
        for e in eps:  # one sequence per trained seat: a skill lasts within its seat
            for seat in e.trained:
                steps = [s for s in e.result.steps if s.agent == seat]
                recorded.append(RecordedEpisode(e.seed, steps, []))
                info = e.result.final_info.get(seat, {})
                finals.append(dict(info.get("predicates", {})))
        found, selections = selection_groups(
            trainer, cfg.adapters.retrieval, recorded, bank, cfg.group_states,
            seed=derive_seed(cfg.seed, "selection-groups", it), final=finals,
        )  # fmt: skip
        samples += found
    stats = {
        adapter: trainer.step(batch).as_dict()
        for adapter, batch in by_adapter(samples).items()
        if len(batch) >= 2
    }
    return stats, actions, selections


def _action_groups(
    trainer: GRPOTrainer,
    cfg: CoevolveConfig,
    eps: list[Episode],
    it: int,
    contracts: dict[str, frozenset[str]],
    weights: ActionTakingWeights,
    max_steps: int | None,
) -> tuple[list[Sample], GroupReport]:
    """Same-prompt groups of the action adapter (single-player or one seat's decisions)."""
    assert cfg.adapters.action is not None and cfg.lookahead is not None
    seed = derive_seed(cfg.seed, "groups", it)
    spec = GAMES[cfg.game]  # cfg.game is the key the config resolved
    env = make_env(spec, max_steps, cfg.env_kwargs)
    try:
        env.reset(seed=eps[0].seed)
        if spec.multiplayer:
            config = SeatGroupConfig(states=cfg.group_states, lookahead=cfg.lookahead)
            return seat_groups(
                trainer, cfg.adapters.action, cfg.game, eps, env, contracts, config,
                seed=seed, weights=weights,
            )  # fmt: skip
        recorded = [RecordedEpisode(e.seed, e.result.steps, e.snapshots) for e in eps]
        groups = GroupConfig(states=cfg.group_states, lookahead=cfg.lookahead)
        return state_groups(
            trainer, cfg.adapters.action, recorded, env, contracts, groups,
            seed=seed, weights=weights,
        )  # fmt: skip
    finally:
        env.close()


def bank_update(
    trainer: GRPOTrainer,
    cfg: CoevolveConfig,
    bank: SkillBank,
    rollouts: Path,
    it: int,
    trajs: list[Trajectory],
    served: ChatBackend | None = None,
) -> tuple[Any, dict[str, Any]]:
    """The skill-bank agent's update over the replay window, then GRPO on each bank stage.

    Every LLM stage is served by a :class:`~cosplay_agents.training.rollout.chat.BankSampler`; its
    groups are scored by :func:`~cosplay_agents.training.credit.bank_rewards.score_group`. Replies
    that are not trained on go to ``served`` when given (the rollout server). Returns the
    update report and the per-adapter step stats (with the groups per stage).
    """
    sampler = BankSampler(
        trainer,
        group_size=trainer.config.group_size,
        max_prompt_tokens=cfg.max_prompt_tokens,
        max_groups=cfg.bank_groups,
        served=served,
    )
    agent = SkillBankAgent(
        bank,
        reranker=sampler,
        summariser=sampler,
        protocol_writer=sampler,
        curator=sampler,
        adapters=cfg.adapters,
    )
    report = agent.update(replay_window(rollouts, it, cfg.bank_window) + trajs)
    samples: list[Sample] = []
    groups: dict[str, int] = {}
    for function in BANK_FUNCTIONS:
        if cfg.adapters.adapter_for(function) is None:
            continue
        stage = [g for g in sampler.groups if g.stage == function]
        groups[function] = len(stage)
        for g in stage:
            g.rewards = score_group(g.stage, g.texts, g.context, bank)
            for s, r in zip(g.samples, g.rewards, strict=True):
                s.reward = float(r)
                samples.append(s)
    stats: dict[str, Any] = {
        adapter: trainer.step(batch).as_dict() for adapter, batch in by_adapter(samples).items()
    }
    stats["bank_groups"] = groups
    stats["bank_prompts_too_long"] = sampler.too_long
    return report, stats
