"""The co-evolution loop: cold start, then iterations of rollouts, GRPO and bank update.

One iteration, in this order (rollouts and updates alternate, so no update trains on a stale
policy; the trainer refuses stale samples outright):

1. **Rollouts**: the real decision agent (:class:`~cosplay_agents.decision.agent.SkillAgent`
   over a :class:`~cosplay_agents.training.chat.TrainerChatBackend`) plays ``group_size``
   episodes from each of ``seeds_per_iteration`` training seeds through the harness's episode
   loop, with the current bank. Every model call's sampled tokens and log-probabilities are
   in the step records; trajectories are written as MCAP.
2. **GRPO on the decision adapters**: ``action_taking`` on episode returns (Appendix D
   action-taking reward summed over the episode; advantages normalised over the episodes of
   one seed, each decision gets its episode's advantage) and ``skill_retrieval`` on the
   reward of each chosen skill (normalised over the selections from one seed).
3. **Bank update** by the skill-bank agent, whose LLM hooks are a
   :class:`~cosplay_agents.training.chat.BankSampler`: each hook samples ``G`` completions
   with its adapter (``segmentation``, ``contract``, ``curator``), acts on the first, and
   the groups are then scored (:mod:`~cosplay_agents.training.bank_rewards`) and trained on
   with GRPO, one adapter at a time.
4. **Validation** on held-out seeds; the best iteration is chosen on validation return, never
   on training reward. Evaluation seeds (used at the end and by the ablations) are disjoint
   from both.
5. **Checkpoint** (atomic: adapters, optimisers, rng, bank, metrics) and plots.

Single-player games (2048, Tetris, Candy Crush, Super Mario Bros).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cosplay_agents.baselines import make_baseline
from cosplay_agents.core.adapters import BANK_FUNCTIONS, DEFAULT_ADAPTERS, AdapterMap
from cosplay_agents.core.seeding import derive_seed
from cosplay_agents.core.trajectory import Trajectory, write_mcap
from cosplay_agents.decision.agent import SkillAgent
from cosplay_agents.skills.bank import SkillBank
from cosplay_agents.skills.pipeline import SkillBankAgent
from cosplay_agents.training.adapters import AdapterModel, LoraSettings
from cosplay_agents.training.bank_rewards import score_group
from cosplay_agents.training.bank_teacher import scripted_bank_examples
from cosplay_agents.training.chat import BankSampler, TrainerChatBackend
from cosplay_agents.training.checkpoint import latest_checkpoint, load_checkpoint, save_checkpoint
from cosplay_agents.training.grpo import GRPOTrainer, Sample, group_advantages
from cosplay_agents.training.grpo_config import GRPOConfig, game_schedule
from cosplay_agents.training.plots import plot_run
from cosplay_agents.training.rewards import ActionTakingWeights
from cosplay_agents.training.rollout import (
    Episode,
    TeacherAgent,
    TeacherBackend,
    decision_samples,
    episode_reward,
    play_episodes,
    recorded_trajectories,
)
from cosplay_agents.training.sft import SFTConfig, examples_from_trajectories, train_sft
from cosplay_envs.catalog import resolve_game

__all__ = ["CoevolveConfig", "coevolve", "episode_reward", "play_episodes"]


def _seed(*parts: object) -> int:

    return derive_seed(*parts)


@dataclass
class CoevolveConfig:
    """Everything a co-evolution run depends on (recorded in ``run_dir/config.json``).

    Attributes:
        game: harness game key (single-player: 2048, tetris, candy, mario).
        run_dir: output folder (checkpoints, rollouts, metrics, plots).
        model: local Hugging Face folder, or ``"tiny"`` (random test model).
        iterations: co-evolution iterations (default: the game's Table 4 total).
        seeds_per_iteration: training seeds (GRPO groups) per iteration.
        group_size: rollouts per training seed.
        max_steps: episode horizon.
        validation_seeds: held-out seeds that choose the best checkpoint.
        eval_seeds: seeds of the final evaluation (disjoint from training and validation).
        sft_episodes: scripted-teacher episodes for cold start (0: no SFT).
        sft_epochs: cold-start epochs.
        seed: seed of the trainer's random stream.
        lora: adapter settings.
        grpo: GRPO overrides on top of the game's Table 4 row.
        max_new_tokens: reply length cap.
        max_prompt_tokens: prompts longer than this keep their last tokens.
        max_view_chars: how much of the env's text view the agent's prompt shows.
        skills: False trains without a skill bank (the "GRPO without skills" ablation run).
        bank_groups: most sampled groups per skill-bank stage per iteration.
        bank_sft_episodes: scripted episodes the skill-bank adapters' cold start decodes
            (the decision teacher's episodes count towards it; 0 with ``sft_episodes`` 0).
        teacher_trajectories: MCAP files or folders of them recorded by any decision agent
            run (e.g. ``SkillAgent`` over a strong OpenAI-compatible model in the harness);
            their model calls join the scripted teacher's as cold-start data.
        dtype: torch dtype the base model loads in (``bfloat16`` halves GPU memory).

    Raises:
        ValueError: validation and evaluation seeds overlap.
    """

    game: str
    run_dir: Path
    model: str = "tiny"
    iterations: int | None = None
    seeds_per_iteration: int = 2
    group_size: int = 4
    max_steps: int = 20
    validation_seeds: tuple[int, ...] = (100_000, 100_001)
    eval_seeds: tuple[int, ...] = (200_000, 200_001, 200_002, 200_003)
    sft_episodes: int = 2
    sft_epochs: int = 2
    seed: int = 0
    lora: LoraSettings = field(default_factory=LoraSettings)
    adapters: AdapterMap = DEFAULT_ADAPTERS
    grpo: dict[str, Any] = field(default_factory=dict)
    max_new_tokens: int = 8
    max_prompt_tokens: int = 768
    max_view_chars: int = 600
    skills: bool = True
    bank_groups: int = 4
    bank_sft_episodes: int = 8
    teacher_trajectories: tuple[str, ...] = ()
    dtype: str = "float32"

    def __post_init__(self) -> None:
        self.game = resolve_game(self.game).key
        if set(self.validation_seeds) & set(self.eval_seeds):
            both = sorted(set(self.validation_seeds) & set(self.eval_seeds))
            raise ValueError(
                "validation seeds choose the best checkpoint and must be disjoint from the "
                f"evaluation seeds; both hold {both}"
            )

    def train_seeds(self, iteration: int) -> list[int]:
        """Training seeds of an iteration (disjoint from validation and evaluation seeds)."""
        k = self.seeds_per_iteration
        seeds = [iteration * k + j for j in range(k)]
        if set(seeds) & (set(self.validation_seeds) | set(self.eval_seeds)):
            raise ValueError("training seeds overlap validation/evaluation seeds")
        return seeds


class _Run:
    """State of one run (built by :func:`coevolve`)."""

    def __init__(self, cfg: CoevolveConfig, log: Callable[[str], None]) -> None:

        self.cfg, self.log = cfg, log
        self.run_dir = Path(cfg.run_dir)
        schedule = game_schedule(cfg.game)
        self.iterations = cfg.iterations or schedule.total_steps
        grpo: GRPOConfig = schedule.grpo.with_overrides(
            group_size=cfg.group_size, max_new_tokens=cfg.max_new_tokens, **cfg.grpo
        )
        self.model = AdapterModel.from_pretrained(
            cfg.model, names=cfg.adapters.names(), settings=cfg.lora, dtype=cfg.dtype
        )
        self.trainer = GRPOTrainer(self.model, grpo, seed=cfg.seed)
        self.bank = SkillBank(game=cfg.game)
        self.metrics: list[dict[str, Any]] = []
        self.best: dict[str, Any] = {"iteration": None, "validation": -np.inf}
        self.weights = ActionTakingWeights()

    def agent(self, bank: Any, seed: int, adapters: bool = True) -> Any:
        """The decision agent over the training model (``bank=None``: no skills)."""
        cfg = self.cfg
        backend = TrainerChatBackend(self.trainer, max_prompt_tokens=cfg.max_prompt_tokens)
        return SkillAgent(
            backend,
            cfg.game,
            bank=bank,
            skills="bank" if bank is not None else "none",
            use_adapters=adapters,
            adapters=self.cfg.adapters,
            max_tokens=cfg.max_new_tokens,
            max_view_chars=cfg.max_view_chars,
            history=3,
            seed=seed,
            name="cosplay-train",
        )

    def current_bank(self) -> Any:
        return self.bank if self.cfg.skills else None

    def evaluate(self, seeds: Sequence[int], bank: Any = "current") -> float:
        bank = self.current_bank() if bank == "current" else bank
        eps = play_episodes(
            self.cfg.game,
            lambda s, k: self.agent(bank, _seed("eval", s)),
            seeds,
            self.cfg.max_steps,
        )
        return float(np.mean([e.result.returns["player"] for e in eps]))

    def cold_start(self) -> dict[str, Any]:

        cfg = self.cfg
        seeds = [-(1 + j) % (2**31) for j in range(cfg.sft_episodes)]  # never a train seed

        def teacher(seed: int, k: int) -> Any:
            agent = SkillAgent(
                TeacherBackend(cfg.adapters),
                cfg.game,
                skills="none",
                use_adapters=True,
                adapters=self.cfg.adapters,
                max_view_chars=cfg.max_view_chars,
                history=3,
                name="teacher",
            )
            return TeacherAgent(make_baseline("scripted", cfg.game, seed), agent)

        eps = play_episodes(cfg.game, teacher, seeds, cfg.max_steps)
        trajs = [self._trajectory(f"teacher-{e.seed}", e, "scripted") for e in eps]
        trajs += recorded_trajectories(cfg.teacher_trajectories, cfg.game)
        examples = examples_from_trajectories(trajs)
        if cfg.skills:
            examples += scripted_bank_examples(
                cfg.game, trajs, cfg.bank_sft_episodes, cfg.max_steps, len(seeds)
            )
        sft = SFTConfig(epochs=cfg.sft_epochs, seed=cfg.seed, max_length=cfg.max_prompt_tokens)
        history = train_sft(self.model, examples, sft) if examples else {}
        counts = {a: sum(e.adapter == a for e in examples) for a in self.model.names}
        return {
            "sft_examples": len(examples),
            "sft_examples_per_adapter": counts,
            "sft_loss": history.get(str(cfg.adapters.action), []),
            "sft_loss_per_adapter": history,
        }

    def _trajectory(self, episode_id: str, ep: Episode, agent: str) -> Trajectory:
        final = ep.result.final_info.get("player", {})
        meta = {"final_predicates": {"player": dict(final.get("predicates", {}))}}
        return Trajectory(
            episode_id, self.cfg.game, ep.seed, {"player": agent}, ep.result.steps, meta
        )

    def _decision_updates(self, eps: list[Episode]) -> tuple[dict[str, Any], list[float]]:
        samples, returns, owner = decision_samples(eps, self.current_bank(), self.weights)
        adv, flat = group_advantages(
            returns, [f"seed-{e.seed}" for e in eps], adv_clip=self.trainer.config.adv_clip
        )
        stats: dict[str, Any] = {}
        if samples["action"]:
            per = [adv[e] for e in owner]
            st = self.trainer.step(samples["action"], advantages=per).as_dict()
            st["zero_spread_groups"] = flat  # counted over seeds (episodes), not samples
            stats["action"] = st
        if len(samples["retrieval"]) >= 2:
            stats["retrieval"] = self.trainer.step(samples["retrieval"]).as_dict()
        return stats, returns

    def _bank_update(self, trajs: list[Trajectory]) -> tuple[Any, dict[str, Any]]:

        sampler = BankSampler(
            self.trainer,
            group_size=self.trainer.config.group_size,
            max_prompt_tokens=self.cfg.max_prompt_tokens,
            max_groups=self.cfg.bank_groups,
        )
        agent = SkillBankAgent(
            self.bank,
            reranker=sampler,
            summariser=sampler,
            curator=sampler,
            adapters=self.cfg.adapters,
        )
        report = agent.update(trajs)
        stats: dict[str, Any] = {}
        for function in BANK_FUNCTIONS:
            adapter = self.cfg.adapters.adapter_for(function)
            batch: list[Sample] = []
            for g in (g for g in sampler.groups if g.stage == function):
                g.rewards = score_group(g.stage, g.texts, g.context, self.bank)
                for s, r in zip(g.samples, g.rewards, strict=True):
                    s.reward = float(r)
                    batch.append(s)
            if batch:
                stats[function] = self.trainer.step(batch).as_dict()
            else:
                stats[function] = {"adapter": adapter, "samples": 0, "groups": 0}
        return report, stats

    def iterate(self, it: int) -> dict[str, Any]:
        cfg = self.cfg
        seeds = [s for s in cfg.train_seeds(it) for _ in range(cfg.group_size)]
        bank = self.current_bank()
        eps = play_episodes(
            cfg.game,
            lambda s, k: self.agent(bank, _seed(cfg.seed, "train", it, s, k)),
            seeds,
            cfg.max_steps,
        )
        grpo, returns = self._decision_updates(eps)
        trajs = []
        for k, ep in enumerate(eps):
            traj = self._trajectory(f"iter{it:04d}-seed{ep.seed}-{k}", ep, "cosplay-train")
            write_mcap(
                self.run_dir / "rollouts" / f"iter-{it:04d}" / f"{traj.episode_id}.mcap", traj
            )
            trajs.append(traj)
        bank_summary: dict[str, Any] = {}
        if cfg.skills:
            report, bank_stats = self._bank_update(trajs)
            grpo.update(bank_stats)
            bank_summary = report.summary()
        validation = self.evaluate(cfg.validation_seeds)
        counts = [e.policy.counts for e in eps]
        action = grpo.get("action", {})
        return {
            "iteration": it,
            "train_env_return": float(np.mean([e.result.returns["player"] for e in eps])),
            "train_shaped_return": float(np.mean(returns)),
            "validation_return": validation,
            "zero_spread_seeds": action.get("zero_spread_groups", 0),
            "parse_failures": int(sum(c["fallbacks"] for c in counts)),
            "decisions": int(sum(c["decisions"] for c in counts)),
            "skill_switches": int(sum(c["switches"] for c in counts)),
            "bank_skills": len(self.bank.active_skills()),
            "bank": bank_summary,
            "grpo": grpo,
        }

    def save(self, it: int) -> None:
        state = {"metrics": self.metrics, "best": self.best}
        save_checkpoint(
            self.run_dir / "checkpoints",
            it,
            self.model,
            self.trainer,
            state=state,
            bank=self.bank.to_dict(),
        )
        (self.run_dir / "metrics.json").write_text(
            json.dumps(self.metrics, indent=1, default=float)
        )


def coevolve(cfg: CoevolveConfig, log: Callable[[str], None] = print) -> dict[str, Any]:
    """Run (or resume) a co-evolution run; returns the summary also written to ``summary.json``."""
    run = _Run(cfg, log)
    run.run_dir.mkdir(parents=True, exist_ok=True)
    (run.run_dir / "config.json").write_text(json.dumps(asdict(cfg), indent=1, default=str))
    latest = latest_checkpoint(run.run_dir / "checkpoints")
    if latest is not None:
        ck = load_checkpoint(latest, run.model, run.trainer)
        run.metrics, run.best = list(ck.state["metrics"]), dict(ck.state["best"])
        run.bank = SkillBank.from_dict(ck.bank) if ck.bank else run.bank
        start = ck.iteration + 1
        log(f"resumed from {latest.name}")
    else:
        info = run.cold_start() if cfg.sft_episodes else {"sft_examples": 0, "sft_loss": []}
        validation = run.evaluate(cfg.validation_seeds)
        run.metrics.append(
            {"iteration": 0, "validation_return": validation, "bank_skills": 0, **info}
        )
        run.best = {"iteration": 0, "validation": validation}
        run.save(0)
        log(
            f"cold start: {info['sft_examples']} teacher decisions, "
            f"validation return {validation:.2f}"
        )
        start = 1
    for it in range(start, run.iterations + 1):
        row = run.iterate(it)
        run.metrics.append(row)
        if row["validation_return"] > run.best["validation"]:
            run.best = {"iteration": it, "validation": row["validation_return"]}
        run.save(it)
        plot_run(run.metrics, run.run_dir / "plots")
        log(
            f"iter {it}: train return {row['train_env_return']:.2f}, "
            f"validation {row['validation_return']:.2f}, skills {row['bank_skills']}, "
            f"kl {row['grpo'].get('action', {}).get('kl', 0.0):.4f}, "
            f"flat groups {row['zero_spread_seeds']}, "
            f"bank groups {[row['grpo'].get(a, {}).get('groups', 0) for a in BANK_FUNCTIONS]}"
        )
    best_dir = run.run_dir / "checkpoints" / f"iter-{run.best['iteration']:04d}"
    ck = load_checkpoint(best_dir, run.model, run.trainer)
    best_bank = SkillBank.from_dict(ck.bank) if ck.bank else SkillBank(game=cfg.game)
    evaluation = run.evaluate(cfg.eval_seeds, bank=best_bank if cfg.skills else None)
    summary = {
        "best": run.best,
        "evaluation_return": evaluation,
        "eval_seeds": list(cfg.eval_seeds),
        "iterations": run.iterations,
    }
    (run.run_dir / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    plot_run(run.metrics, run.run_dir / "plots")
    log(
        f"best iteration {run.best['iteration']} (validation {run.best['validation']:.2f}); "
        f"evaluation return {evaluation:.2f}"
    )
    return summary
