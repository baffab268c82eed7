"""How the learning benchmark trains its conditions: SFT, GRPO on state groups, co-evolution.

Kept apart from the command (``__main__``) so that what each condition is trained on, and
with which settings, reads on its own; every trained condition is then evaluated by the same
functions (``evaluate``) on the same held-out states.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym

from benchmarks.learning.evaluate import Condition, State
from cosplay_agents.core.seeding import derive_seed
from cosplay_agents.core.trajectory import Step
from cosplay_agents.training.credit.groups import GroupConfig, RecordedEpisode, state_groups
from cosplay_agents.training.defaults import reply_budget
from cosplay_agents.training.optim.grpo_config import game_schedule
from cosplay_agents.training.optim.sft import SFTExample

#: Seeds the co-evolution run validates on (it keeps its best checkpoint by them): disjoint
#: from the benchmark's state and episode seeds.
COEVOLVE_VALIDATION = (70_000, 70_001)
COEVOLVE_EVAL = (80_000,)  # its own end-of-run check; the tables here evaluate it afresh


def sft_examples(taught: list[Any]) -> list[SFTExample]:
    """The teacher's rendered replies as SFT examples, with the full agent prompt."""
    return [
        SFTExample(
            "action_taking",
            r.prompt[-1]["content"],
            r.calls[-1].completion,
            messages=tuple((m["role"], m["content"]) for m in r.prompt),
        )
        for r in taught
    ]


def run_grpo(
    args: argparse.Namespace, trainer: Any, train: list[State], taught: list[Any], env: gym.Env
) -> list[dict[str, Any]]:
    """GRPO on same-prompt groups of the training states, rewarded by the teacher's value."""
    episodes = [
        RecordedEpisode(
            i,
            [
                Step(
                    0,
                    "player",
                    "",
                    0,
                    "",
                    0.0,
                    dict(s.info.get("predicates", {})),
                    extras=r.as_dict(),
                )
            ],
            [s.snapshot],
        )
        for i, (s, r) in enumerate(zip(train, taught, strict=True))
    ]
    log = []
    for it in range(args.grpo_iterations):
        samples, group_report = state_groups(
            trainer,
            "action_taking",
            episodes,
            env,
            {},
            GroupConfig(states=args.grpo_states, lookahead=0),
            seed=derive_seed(args.seed, "grpo", it),
            outcome=lambda episode, t, action: train[episode.seed].values.get(int(action), 0.0),
        )
        step = trainer.step(samples).as_dict()
        log.append({**group_report.as_dict(), "kl": step["kl"], "loss": step["loss"]})
        print(f"grpo {it + 1}/{args.grpo_iterations}: {log[-1]}", file=sys.stderr)
    return log


def run_coevolve(args: argparse.Namespace) -> tuple[Condition, dict[str, Any]]:
    """``cosplay coevolve`` on 2048 with the bank, then its best checkpoint as a condition."""
    from cosplay_agents.skills.bank import SkillBank  # noqa: PLC0415  (heavy imports on use)
    from cosplay_agents.training.loop import CoevolveConfig, coevolve  # noqa: PLC0415
    from cosplay_agents.training.optim.adapters import AdapterModel  # noqa: PLC0415
    from cosplay_agents.training.optim.checkpoint import load_checkpoint  # noqa: PLC0415
    from cosplay_agents.training.optim.grpo import GRPOTrainer  # noqa: PLC0415

    base = args.out.parent if args.out else Path(".")
    cfg = CoevolveConfig(
        game="2048",
        run_dir=args.coevolve_dir or base / "learning-coevolve",
        model=args.model,
        iterations=args.coevolve_iterations,
        episodes_per_iteration=args.coevolve_episodes,
        max_steps=args.coevolve_horizon,
        group_size=args.group_size,
        group_states=args.grpo_states,
        validation_seeds=COEVOLVE_VALIDATION,
        eval_seeds=COEVOLVE_EVAL,
        sft_episodes=args.coevolve_sft_episodes,
        sft_epochs=args.sft_epochs,
        sft_decision_weight=args.decision_weight,
        seed=args.seed,
        grpo={"epochs": args.grpo_epochs} if args.grpo_epochs else {},
        max_prompt_tokens=args.max_prompt_tokens,
    )
    summary = coevolve(cfg, log=lambda line: print(f"coevolve: {line}", file=sys.stderr))
    # The run's best checkpoint, loaded as the loop itself builds its model and trainer.
    model = AdapterModel.from_pretrained(
        cfg.model, names=cfg.adapters.names(), settings=cfg.lora, dtype=cfg.dtype, seed=cfg.seed
    )
    tokens = reply_budget("2048", model.tokenizer, cfg.adapters).tokens
    grpo = game_schedule("2048").grpo.with_overrides(
        group_size=cfg.group_size, max_new_tokens=tokens, **cfg.grpo
    )
    trainer = GRPOTrainer(model, grpo, seed=cfg.seed)
    best = summary["best"]["iteration"]
    ck = load_checkpoint(Path(cfg.run_dir) / "checkpoints" / f"iter-{best:04d}", model, trainer)
    bank = SkillBank.from_dict(ck.bank) if ck.bank else SkillBank(game="2048")
    metrics = json.loads((Path(cfg.run_dir) / "metrics.json").read_text())
    keep = ("iteration", "validation_return", "fallback_rate", "bank_skills", "train_env_return")
    extra = {
        "best_iteration": best,
        "bank_skills": len(bank.active_skills()),
        "run_dir": str(cfg.run_dir),
        "iterations": [{k: row[k] for k in keep if k in row} for row in metrics],
    }
    return Condition(trainer, True, cfg.adapters, bank, max_tokens=tokens), extra
