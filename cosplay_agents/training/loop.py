"""The co-evolution loop: cold start, then iterations of rollouts, GRPO and bank update.

One iteration, in this order (rollouts and updates alternate, so no update trains on a stale
policy; the trainer refuses stale samples outright):

1. **Rollouts**: the real decision agent (:class:`~cosplay_agents.decision.agent.SkillAgent`
   over a :class:`~cosplay_agents.training.rollout.chat.TrainerChatBackend`) plays Table 4's
   episodes per step, one training seed each, through the harness's episode loop with the current
   bank, at the env's step cap unless a shorter (labelled) horizon is set. The env state before
   every step is kept (:class:`~cosplay_agents.training.credit.groups.SnapshotRecorder`);
   trajectories are written as MCAP.
2. **GRPO on the decision adapters**: the action adapter on same-prompt groups with
   per-decision credit (:func:`~cosplay_agents.training.credit.groups.state_groups`: ``G``
   completions of one recorded prompt, each played from that decision's state and rewarded by
   its own step's Appendix D reward plus a short shared lookahead; unusable replies get a
   format penalty), and the retrieval adapter on same-prompt groups of recorded skill
   selections (:func:`~cosplay_agents.training.credit.selection_groups.selection_groups`).
3. **Bank update** by the skill-bank agent over a replay window of the last iterations'
   trajectories (earlier evidence is re-segmented with the improved bank; older evidence is
   kept as decoded), with every LLM stage (re-ranking, contracts, protocol writing, curator)
   served by a :class:`~cosplay_agents.training.rollout.chat.BankSampler`: each stage's groups are
   scored (:mod:`~cosplay_agents.training.credit.bank_rewards`) and trained on with GRPO.
4. **Validation** on held-out seeds; the best iteration is chosen on validation return, never
   on training reward. Evaluation seeds (used at the end and by the ablations) are disjoint
   from both.
5. **Checkpoint** (atomic: adapters, optimisers, rng, bank, metrics) every Table 4 interval,
   whenever validation improves, and at the end, so the best is always kept and a run killed
   between checkpoints resumes to the same result.

With ``rollout_server`` set, a server plays steps 1 and 4 (GRPO groups are sampled here) and
every adapter a step changed is pushed to it (:mod:`~cosplay_agents.training.rollout.server`).
One update per adapter *name*: a merged map (one adapter for every function) trains an
iteration's decision and bank samples in one step each.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from cosplay_agents.core.atomic import write_text_atomic
from cosplay_agents.core.seeding import derive_seed
from cosplay_agents.core.trajectory import write_mcap
from cosplay_agents.decision.agent import SkillAgent
from cosplay_agents.harness.games import GAMES
from cosplay_agents.skills.bank import SkillBank
from cosplay_agents.training.credit.groups import SnapshotRecorder
from cosplay_agents.training.credit.rewards import ActionTakingWeights
from cosplay_agents.training.credit.seat_groups import AECSnapshotRecorder
from cosplay_agents.training.defaults import Horizon, horizon, reply_budget
from cosplay_agents.training.optim.adapters import AdapterModel
from cosplay_agents.training.optim.checkpoint import (
    latest_checkpoint,
    load_checkpoint,
    save_checkpoint,
)
from cosplay_agents.training.optim.distributed import DataParallel
from cosplay_agents.training.optim.grpo import GRPOTrainer
from cosplay_agents.training.optim.grpo_config import GAME_SCHEDULES
from cosplay_agents.training.optim.sft import SFTConfig, train_sft
from cosplay_agents.training.plots import plot_run
from cosplay_agents.training.rollout.agent import training_agent
from cosplay_agents.training.rollout.chat import TrainerChatBackend
from cosplay_agents.training.rollout.cold_start import cold_start_data
from cosplay_agents.training.rollout.episodes import (
    Episode,
    episode_reward,
    episode_trajectory,
    play_episodes,
    rotating_seats,
)
from cosplay_agents.training.rollout.server import RolloutServer, rollout_server_for
from cosplay_agents.training.run_config import CoevolveConfig
from cosplay_agents.training.updates import (
    bank_update,
    decision_updates,
    replay_window,
    rollout_dir,
)

__all__ = [
    "CoevolveConfig",
    "coevolve",
    "episode_reward",
    "play_episodes",
    "replay_window",
    "rollout_dir",
]


def _run_horizon(cfg: CoevolveConfig, log: Callable[[str], None]) -> Horizon:
    """The run's horizon; the log says when it, or the env, is not the paper's protocol."""
    run_horizon = horizon(cfg.game, cfg.max_steps)
    if run_horizon.reduced:
        log(
            f"reduced horizon: {run_horizon.steps} steps of the env's "
            f"{run_horizon.env_cap or 'rules-defined end'} (not the paper's protocol)"
        )
    if cfg.env_kwargs:
        log(f"env settings {cfg.env_kwargs} (the paper's runs use the env defaults)")
    return run_horizon


def _load_model(cfg: CoevolveConfig, parallel: DataParallel | None) -> AdapterModel:
    """The base model with the run's adapters, on this process's device."""
    return AdapterModel.from_pretrained(
        cfg.model,
        names=cfg.adapters.names(),
        settings=cfg.lora,
        dtype=cfg.dtype,
        device=str(parallel.device) if parallel is not None else cfg.device,
        seed=cfg.seed,
    )


class _Run:
    """State of one run (built by :func:`coevolve`)."""

    def __init__(self, cfg: CoevolveConfig, log: Callable[[str], None]) -> None:
        # Under `accelerate launch` every rank replays the same seeded rollouts (the trainer
        # checks each step's batch agrees) into its own folder; rank 0's is the run's and logs.
        self.parallel = DataParallel.from_environment()
        main = self.parallel is None or self.parallel.is_main
        self.cfg, self.log = cfg, log if main else (lambda line: None)
        self.run_dir = Path(cfg.run_dir)
        if not main:
            self.run_dir = self.run_dir / "ranks" / f"rank-{self.parallel.rank}"
        if self.parallel is not None and cfg.rollout_server:
            raise ValueError(
                "--rollout-server with several training processes is not supported yet: "
                "run the trainer in one process beside the server, or drop --rollout-server"
            )
        schedule = GAME_SCHEDULES[cfg.game]  # cfg.game is the key the config resolved
        self.iterations = cfg.iterations or schedule.total_steps
        self.interval = cfg.checkpoint_interval or schedule.checkpoint_interval
        self.multiplayer = GAMES[cfg.game].multiplayer
        self.horizon = _run_horizon(cfg, log)
        self.model = _load_model(cfg, self.parallel)
        self.reply = reply_budget(
            cfg.game, self.model.tokenizer, cfg.adapters, requested=cfg.max_new_tokens
        )
        grpo = schedule.grpo.with_overrides(
            group_size=cfg.group_size, max_new_tokens=self.reply.tokens, **cfg.grpo
        )
        self.trainer = GRPOTrainer(self.model, grpo, seed=cfg.seed, parallel=self.parallel)
        self.bank = SkillBank(game=cfg.game)
        self.metrics: list[dict[str, Any]] = []
        self.best: dict[str, Any] = {"iteration": None, "validation": -np.inf}
        self.weights = ActionTakingWeights()
        self.server: RolloutServer | None = rollout_server_for(cfg, self.model, self.run_dir)

    def publish(self) -> None:
        """Bring the rollout server up to the trainer's adapter versions (if there is one)."""
        if self.server is not None:
            self.server.sync(self.trainer.versions, self.log)

    def served(self) -> dict[str, Any]:
        """The rollout server's counters since the last row (for a metrics row), or nothing."""
        return {"rollout_server": self.server.drain()} if self.server is not None else {}

    def backend(self, greedy: bool = False) -> Any:
        """Where the agent's calls go: the rollout server, else the trainer's model."""
        budget = self.cfg.max_prompt_tokens
        if self.server is not None:
            return self.server.backend(self.trainer.config, budget)
        return TrainerChatBackend(self.trainer, max_prompt_tokens=budget, greedy=greedy)

    def settings(self) -> dict[str, Any]:
        """What the run derived from the game and model (recorded beside the config)."""
        return {
            "horizon": self.horizon.as_dict(),
            "reply_budget": self.reply.as_dict(),
            "iterations": self.iterations,
            "checkpoint_interval": self.interval,
            "episodes_per_iteration": len(self.cfg.train_seeds(1)),
            "grpo": asdict(self.trainer.config),
        }

    def agent(self, bank: SkillBank | None, seed: int, greedy: bool = False) -> SkillAgent:
        """The decision agent over the training model (``bank=None``: no skills).

        ``greedy`` is evaluation's decoding (see :class:`TrainerChatBackend`); the prompt
        budget is the backend's (the run's ``max_prompt_tokens``).
        """
        return training_agent(
            self.backend(greedy),
            self.cfg.game,
            self.cfg.adapters,
            name="cosplay-train",
            bank=bank,
            max_tokens=self.reply.tokens,
            max_view_chars=self.cfg.max_view_chars,
            seed=seed,
        )

    def current_bank(self) -> SkillBank | None:
        return self.bank if self.cfg.skills else None

    def evaluate(self, seeds: Sequence[int], bank: Any = "current") -> float:
        """Mean return of the trained agent over :meth:`evaluation_episodes`."""
        return float(np.mean([e.trained_return() for e in self.evaluation_episodes(seeds, bank)]))

    def evaluation_episodes(self, seeds: Sequence[int], bank: Any = "current") -> list[Episode]:
        """One episode per seed of the agent with ``bank`` (``"current"``: the run's own).

        In a multi-player game it takes one seat per episode (rotating) against the fixed
        validation opponents, never against itself: a moving self-play opponent would make
        two iterations' numbers incomparable.
        """
        bank = self.current_bank() if bank == "current" else bank
        cfg = self.cfg

        def learner(seed: int, k: int) -> SkillAgent:
            return self.agent(bank, derive_seed("eval", seed), greedy=True)

        opponents = rotating_seats(cfg.game, learner, cfg.validation_opponents)
        return play_episodes(
            cfg.game,
            learner,
            seeds,
            self.horizon.steps,
            seats_for=opponents if self.multiplayer else None,
            env_kwargs=cfg.env_kwargs,
        )

    def cold_start(self) -> dict[str, Any]:
        """SFT of every adapter on the scripted teacher's episodes; the bank starts from them."""
        cfg = self.cfg
        data = cold_start_data(cfg, self.horizon.steps)
        examples = data.examples
        if data.bank is not None:
            self.bank = data.bank
            for traj in data.bank_trajectories:  # iteration 0 of the bank's replay window
                write_mcap(self._rollouts(0) / f"{traj.episode_id}.mcap", traj)
        sft = SFTConfig(
            epochs=cfg.sft_epochs,
            seed=cfg.seed,
            max_length=cfg.max_prompt_tokens + self.reply.tokens,
            decision_weight=cfg.sft_decision_weight,
        )
        history = train_sft(self.model, examples, sft) if examples else {}
        counts = {a: sum(e.adapter == a for e in examples) for a in self.model.names}
        return {
            "sft_examples": len(examples),
            "sft_examples_per_adapter": counts,
            "sft_loss": history.get(str(cfg.adapters.action), []),
            "sft_loss_per_adapter": history,
            "bank_skills": len(self.bank.active_skills()),
        }

    def _rollouts(self, it: int) -> Path:
        return rollout_dir(self.run_dir / "rollouts", it)

    def iterate(self, it: int) -> dict[str, Any]:
        cfg = self.cfg
        bank = self.current_bank()

        def learner(seed: int, k: int) -> SkillAgent:
            return self.agent(bank, derive_seed(cfg.seed, "train", it, seed, k))

        fixed = None  # self-play (or a single-player game): every seat is the learner
        if cfg.train_opponents:
            fixed = rotating_seats(
                cfg.game, learner, cfg.train_opponents, cfg.train_opponent_options
            )
        eps = play_episodes(
            cfg.game,
            learner,
            cfg.train_seeds(it),
            self.horizon.steps,
            wrap=AECSnapshotRecorder if self.multiplayer else SnapshotRecorder,
            seats_for=fixed,
            env_kwargs=cfg.env_kwargs,
        )
        trajs = []
        for k, ep in enumerate(eps):
            traj = episode_trajectory(
                f"iter{it:04d}-seed{ep.seed}-{k}", cfg.game, ep, "cosplay-train"
            )
            write_mcap(self._rollouts(it) / f"{traj.episode_id}.mcap", traj)
            trajs.append(traj)
        grpo, groups, selections = decision_updates(
            self.trainer, cfg, eps, it, bank, self.weights, self.horizon.steps
        )
        self.publish()  # every adapter a step changed, before the next served call
        bank_summary: dict[str, Any] = {}
        if cfg.skills:
            report, bank_stats = bank_update(
                self.trainer, cfg, self.bank, self.run_dir / "rollouts", it, trajs,
                served=self.backend() if self.server is not None else None,
            )  # fmt: skip
            grpo.update({k: v for k, v in bank_stats.items() if k not in grpo})
            bank_summary = report.summary()
            self.publish()
        validation = self.evaluate(cfg.validation_seeds)
        counts = [e.seat_policies()[s].counts for e in eps for s in e.trained]
        decisions = int(sum(c["decisions"] for c in counts))
        fallbacks = int(sum(c["fallbacks"] for c in counts))
        return {
            "iteration": it,
            "train_env_return": float(np.mean([e.trained_return() for e in eps])),
            "validation_return": validation,
            "decisions": decisions,
            "parse_failures": fallbacks,
            "fallback_rate": fallbacks / decisions if decisions else 0.0,
            "truncations": int(sum(c.get("truncations", 0) for c in counts)),
            "skill_switches": int(sum(c["switches"] for c in counts)),
            "groups": groups.as_dict() if groups is not None else {},
            "selection_groups": selections.as_dict() if selections is not None else {},
            "bank_skills": len(self.bank.active_skills()),
            "bank": bank_summary,
            "grpo": grpo,
            **self.served(),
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
        # atomic: a run killed mid-write must not leave a half metrics file beside a checkpoint
        write_text_atomic(
            self.run_dir / "metrics.json", json.dumps(self.metrics, indent=1, default=float)
        )


def _log_iteration(run: _Run, row: dict[str, Any]) -> None:
    action = row["grpo"].get(str(run.cfg.adapters.action), {})
    run.log(
        f"iter {row['iteration']}: train return {row['train_env_return']:.2f}, "
        f"validation {row['validation_return']:.2f}, skills {row['bank_skills']}, "
        f"fallback rate {row['fallback_rate']:.2f}, kl {action.get('kl', 0.0):.4f}, "
        f"groups {row['groups'].get('groups', 0)} "
        f"(unusable {row['groups'].get('unusable_rate', 0.0):.2f}), "
        f"bank groups {row['grpo'].get('bank_groups', {})}"
    )


def coevolve(cfg: CoevolveConfig, log: Callable[[str], None] = print) -> dict[str, Any]:
    """Run (or resume) a co-evolution run; returns the summary also written to ``summary.json``."""
    run = _Run(cfg, log)
    try:
        summary = _coevolve(run)
        if run.parallel is not None:
            run.parallel.barrier()  # no rank leaves (and tears the process group down) early
        return summary
    finally:
        if run.server is not None:
            run.server.close()


def _coevolve(run: _Run) -> dict[str, Any]:
    cfg, log = run.cfg, run.log
    run.run_dir.mkdir(parents=True, exist_ok=True)
    config = {**asdict(cfg), "derived": run.settings()}
    write_text_atomic(run.run_dir / "config.json", json.dumps(config, indent=1, default=str))
    latest = latest_checkpoint(run.run_dir / "checkpoints")
    if latest is not None:
        ck = load_checkpoint(latest, run.model, run.trainer)
        run.metrics, run.best = list(ck.state["metrics"]), dict(ck.state["best"])
        run.bank = SkillBank.from_dict(ck.bank) if ck.bank else run.bank
        start = ck.iteration + 1
        log(f"resumed from {latest.name}")
        run.publish()
    else:
        info = run.cold_start() if cfg.sft_episodes else {"sft_examples": 0, "sft_loss": []}
        run.publish()  # the cold start's weights are version 0
        validation = run.evaluate(cfg.validation_seeds)
        row = {"iteration": 0, "validation_return": validation, **info, **run.served()}
        run.metrics.append(row)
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
        improved = row["validation_return"] > run.best["validation"]
        if improved:
            run.best = {"iteration": it, "validation": row["validation_return"]}
        # iteration 1 is always kept too: the ablations read its bank ("+ 1st Skill")
        if improved or it in (1, run.iterations) or it % run.interval == 0:
            run.save(it)
        plot_run(run.metrics, run.run_dir / "plots")
        _log_iteration(run, row)
    best_dir = run.run_dir / "checkpoints" / f"iter-{run.best['iteration']:04d}"
    ck = load_checkpoint(best_dir, run.model, run.trainer)
    best_bank = SkillBank.from_dict(ck.bank) if ck.bank else SkillBank(game=cfg.game)
    run.publish()  # the best iteration's versions play the evaluation
    evaluation = run.evaluate(cfg.eval_seeds, bank=best_bank if cfg.skills else None)
    summary = {
        "best": run.best,
        "evaluation_return": evaluation,
        "eval_seeds": list(cfg.eval_seeds),
        "iterations": run.iterations,
        "horizon": run.horizon.as_dict(),
        **run.served(),
    }
    write_text_atomic(run.run_dir / "summary.json", json.dumps(summary, indent=1, default=float))
    plot_run(run.metrics, run.run_dir / "plots")
    log(
        f"best iteration {run.best['iteration']} (validation {run.best['validation']:.2f}); "
        f"evaluation return {evaluation:.2f}"
    )
    return summary
