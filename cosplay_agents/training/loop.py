"""The co-evolution loop: cold start, then iterations of rollouts, GRPO and bank update.

One iteration, in this order (so no update ever trains on a stale policy):

1. **Rollouts** through the harness's episode loop (:func:`~cosplay_agents.harness.episode.
   play_gym`): for each of ``seeds_per_iteration`` training seeds, ``group_size`` episodes
   from that same seed with the current ``action_taking`` adapter and bank. Every decision's
   sampled tokens and log-probabilities are kept; trajectories are written as MCAP.
2. **GRPO** on ``action_taking``: an episode's reward is its sum of per-step action-taking
   rewards (env reward + contract shaping + switching cost); advantages are normalised over
   the episodes of one seed (a group shares its starting point), and each decision gets its
   episode's advantage. Zero-spread seeds are counted and skipped.
3. **Bank update**: the skill-bank agent runs its four stages over the new trajectories.
4. **Validation** on held-out seeds; the best iteration is chosen on validation return, never
   on training reward. Evaluation seeds (used once, at the end) are disjoint from both.
5. **Checkpoint** (atomic) and plots.

Single-player Discrete games only for now (the minimal policy picks numbered actions).
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cosplay_agents.training.adapters import AdapterModel, LoraSettings
from cosplay_agents.training.checkpoint import latest_checkpoint, load_checkpoint, save_checkpoint
from cosplay_agents.training.grpo import GRPOTrainer, group_advantages
from cosplay_agents.training.grpo_config import GRPOConfig, game_schedule
from cosplay_agents.training.reward_parts import satisfied_effects
from cosplay_agents.training.rewards import ActionTakingWeights, action_taking_reward
from cosplay_agents.trajectory import Step, Trajectory, write_mcap

__all__ = ["CoevolveConfig", "coevolve", "episode_reward", "play_episodes"]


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
    grpo: dict[str, Any] = field(default_factory=dict)
    max_new_tokens: int = 8

    def train_seeds(self, iteration: int) -> list[int]:
        """Training seeds of an iteration (disjoint from validation and evaluation seeds)."""
        k = self.seeds_per_iteration
        seeds = [iteration * k + j for j in range(k)]
        if set(seeds) & (set(self.validation_seeds) | set(self.eval_seeds)):
            raise ValueError("training seeds overlap validation/evaluation seeds")
        return seeds


def episode_reward(
    steps: Sequence[Step], contracts: dict[str, frozenset[str]], weights: ActionTakingWeights
) -> float:
    """Sum of per-step action-taking rewards (Appendix D) over one recorded episode.

    A step's skill is ``extras["skill"]`` (a bank skill id); its contract's progress is
    measured from the predicates where the skill became active to those after the step.
    """
    total, active, start = 0.0, None, None
    for t, step in enumerate(steps):
        skill = step.extras.get("skill")
        switched = skill is not None and active is not None and skill != active
        if skill != active:
            active, start = skill, step.predicates
        contract = contracts.get(str(skill), frozenset()) if skill else frozenset()
        after = steps[t + 1].predicates if t + 1 < len(steps) else step.predicates
        before = satisfied_effects(contract, start or {}, step.predicates)
        now = satisfied_effects(contract, start or {}, after)
        total += action_taking_reward(
            step.reward, contract, before, now, switched=switched, weights=weights
        ).total
    return total


def play_episodes(
    game: str, policy_for: Callable[[int], Any], seeds: Sequence[int], max_steps: int
) -> list[Any]:
    """Play one episode per seed through the harness loop; returns (policy, result) pairs."""
    from cosplay_agents.harness.episode import make_env, play_gym
    from cosplay_agents.harness.games import game_spec

    spec = game_spec(game)
    if spec.kind != "gym":
        raise ValueError(
            f"the co-evolution loop drives single-player games; {game!r} is {spec.kind}"
        )
    out = []
    for seed in seeds:
        policy = policy_for(seed)
        policy.reset(seed=seed)
        env = make_env(spec, max_steps, {})
        try:
            out.append((policy, asyncio.run(play_gym(env, policy, seed))))
        finally:
            env.close()
    return out


class _Run:
    """State of one run (built by :func:`coevolve`)."""

    def __init__(self, cfg: CoevolveConfig, log: Callable[[str], None]) -> None:
        from cosplay_agents.skills.bank import SkillBank

        self.cfg, self.log = cfg, log
        self.run_dir = Path(cfg.run_dir)
        schedule = game_schedule(cfg.game)
        self.iterations = cfg.iterations or schedule.total_steps
        grpo: GRPOConfig = schedule.grpo.with_overrides(
            group_size=cfg.group_size, max_new_tokens=cfg.max_new_tokens, **cfg.grpo
        )
        self.model = AdapterModel.from_pretrained(cfg.model, settings=cfg.lora)
        self.trainer = GRPOTrainer(self.model, grpo, seed=cfg.seed)
        self.bank = SkillBank(game=cfg.game)
        self.metrics: list[dict[str, Any]] = []
        self.best: dict[str, Any] = {"iteration": None, "validation": -np.inf}
        self.weights = ActionTakingWeights()

    def policy(
        self, adapter: str | None = "action_taking", bank: Any = "current", group: str = ""
    ) -> Any:
        from cosplay_agents.training.rollout import LMPolicy

        return LMPolicy(self.trainer, adapter, self.bank if bank == "current" else bank, group)

    def evaluate(
        self, seeds: Sequence[int], adapter: str | None = "action_taking", bank: Any = "current"
    ) -> float:
        pairs = play_episodes(
            self.cfg.game, lambda s: self.policy(adapter, bank), seeds, self.cfg.max_steps
        )
        return float(np.mean([r.returns["player"] for _, r in pairs]))

    def cold_start(self) -> dict[str, Any]:
        from cosplay_agents.baselines import make_baseline
        from cosplay_agents.training.rollout import TeacherRecorder
        from cosplay_agents.training.sft import SFTConfig, examples_from_trajectories, train_sft

        seeds = [-(1 + j) % (2**31) for j in range(self.cfg.sft_episodes)]  # never a train seed
        pairs = play_episodes(
            self.cfg.game,
            lambda s: TeacherRecorder(make_baseline("scripted", self.cfg.game, s)),
            seeds,
            self.cfg.max_steps,
        )
        trajs = [
            Trajectory(f"teacher-{s}", self.cfg.game, s, {"player": "scripted"}, r.steps)
            for s, (_, r) in zip(seeds, pairs, strict=True)
        ]
        examples = examples_from_trajectories(trajs)
        history = (
            train_sft(
                self.model, examples, SFTConfig(epochs=self.cfg.sft_epochs, seed=self.cfg.seed)
            )
            if examples
            else {}
        )
        return {"sft_examples": len(examples), "sft_loss": history.get("action_taking", [])}

    def iterate(self, it: int) -> dict[str, Any]:
        from cosplay_agents.skills.pipeline import SkillBankAgent

        cfg = self.cfg
        seeds = [s for s in cfg.train_seeds(it) for _ in range(cfg.group_size)]
        pairs = play_episodes(
            cfg.game, lambda s: self.policy(group=f"seed-{s}"), seeds, cfg.max_steps
        )
        contracts = {s.skill_id: s.contract.literals() for s in self.bank.active_skills()}
        returns = [episode_reward(r.steps, contracts, self.weights) for _, r in pairs]
        adv, flat = group_advantages(
            returns, [f"seed-{s}" for s in seeds], adv_clip=self.trainer.config.adv_clip
        )
        samples, per_sample = [], []
        for (policy, _), a in zip(pairs, adv, strict=True):
            samples += policy.samples
            per_sample += [a] * len(policy.samples)
        stats = self.trainer.step(samples, advantages=per_sample)
        trajs = []
        for k, (seed, (_, r)) in enumerate(zip(seeds, pairs, strict=True)):
            traj = Trajectory(
                f"iter{it:04d}-seed{seed}-{k}", cfg.game, seed, {"player": "cosplay-train"}, r.steps
            )
            write_mcap(
                self.run_dir / "rollouts" / f"iter-{it:04d}" / f"{traj.episode_id}.mcap", traj
            )
            trajs.append(traj)
        report = SkillBankAgent(self.bank).update(trajs)
        validation = self.evaluate(cfg.validation_seeds)
        return {
            "iteration": it,
            "train_env_return": float(np.mean([r.returns["player"] for _, r in pairs])),
            "train_shaped_return": float(np.mean(returns)),
            "validation_return": validation,
            "zero_spread_seeds": flat,
            "parse_failures": int(sum(p.parse_failures for p, _ in pairs)),
            "bank_skills": len(self.bank.active_skills()),
            "bank": report.summary(),
            "grpo": stats.as_dict(),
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
    from cosplay_agents.skills.bank import SkillBank
    from cosplay_agents.training.plots import plot_run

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
            f"kl {row['grpo']['kl']:.4f}, flat groups {row['zero_spread_seeds']}"
        )
    best_dir = run.run_dir / "checkpoints" / f"iter-{run.best['iteration']:04d}"
    ck = load_checkpoint(best_dir, run.model, run.trainer)
    best_bank = SkillBank.from_dict(ck.bank) if ck.bank else SkillBank(game=cfg.game)
    evaluation = run.evaluate(cfg.eval_seeds, bank=best_bank)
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
