"""``cosplay coevolve --game G ...``: run or resume a co-evolution training run.

The main CLI (:mod:`cosplay_agents.cli`) imports this module as a plug-in; importing it
registers the subcommand there. :func:`add_coevolve_parser` and :func:`coevolve_command` also
let any other argparse program mount it. torch is imported only when the command runs.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from cosplay_agents.core.adapters import DEFAULT_ADAPTERS, AdapterMap
from cosplay_agents.core.seeding import seeds_argument
from cosplay_agents.training.evaluate.ablation import run_ablations
from cosplay_agents.training.loop import CoevolveConfig, coevolve
from cosplay_agents.training.optim.adapters import LoraSettings
from cosplay_agents.training.rollout.served_chat import RolloutServerError

__all__ = ["add_coevolve_parser", "coevolve_command", "configure_coevolve_parser"]

_HELP = "co-evolve the decision agent's adapter and the skill bank on one game (GRPO + LoRA)"


def configure_coevolve_parser(p: argparse.ArgumentParser) -> None:
    """Add the ``coevolve`` arguments to ``p``."""
    p.add_argument(
        "--game", required=True, help="2048, tetris, candy, mario, avalon or diplomacy (any alias)"
    )
    p.add_argument(
        "--run-dir", type=Path, default=None, help="output folder (default runs/coevolve-GAME)"
    )
    p.add_argument(
        "--model",
        default="tiny",
        help="local Hugging Face model folder, 'smollm2' (embedded) or 'tiny'",
    )
    p.add_argument("--iterations", type=int, help="co-evolution iterations (default: Table 4)")
    p.add_argument(
        "--episodes-per-iteration",
        type=int,
        help="rollout episodes per iteration, one training seed each (default: Table 4)",
    )
    p.add_argument(
        "--checkpoint-interval", type=int, help="iterations between checkpoints (default: Table 4)"
    )
    p.add_argument(
        "--group-size", type=int, default=4, help="completions per decision state (GRPO's G)"
    )
    p.add_argument(
        "--group-states", type=int, default=16, help="decision states per iteration given a group"
    )
    p.add_argument(
        "--lookahead",
        type=int,
        help="shared play-out steps in a completion's reward (default: 2; avalon: to the "
        "game's end; diplomacy: 28 decisions)",
    )
    p.add_argument(
        "--max-steps",
        type=int,
        help="episode horizon (default: the env's step cap; a shorter one is labelled reduced)",
    )
    p.add_argument(
        "--adapters",
        choices=("separate", "merged"),
        default="separate",
        help="one LoRA adapter per function (the paper's five) or one merged adapter",
    )
    p.add_argument(
        "--bank-window",
        type=int,
        default=3,
        help="iterations of trajectories a bank update decodes",
    )
    p.add_argument(
        "--minibatch",
        type=int,
        help="samples per forward/backward pass in a GRPO update (default: the config's)",
    )
    p.add_argument("--validation-seeds", type=seeds_argument, default=(100000, 100001))
    p.add_argument("--eval-seeds", type=seeds_argument, default=(200000, 200001, 200002, 200003))
    p.add_argument(
        "--sft-episodes", type=int, default=2, help="scripted-teacher episodes (0: none)"
    )
    p.add_argument("--sft-epochs", type=int, default=2)
    p.add_argument(
        "--sft-decision-weight",
        type=float,
        default=10.0,
        help="cold-start loss weight of a reply's move (after ACTION:); 1: plain token mean",
    )
    p.add_argument(
        "--bank-sft-episodes",
        type=int,
        default=8,
        help="scripted episodes the skill-bank adapters' cold start decodes",
    )
    p.add_argument("--lora-r", type=int, default=16)
    p.add_argument("--lora-alpha", type=int, default=32)
    p.add_argument("--lr", type=float, help="GRPO learning rate (default: Table 4)")
    p.add_argument("--kl-coef", type=float, help="KL coefficient (default: Table 4)")
    p.add_argument("--epochs", type=int, help="GRPO epochs (default: Table 4)")
    p.add_argument(
        "--max-new-tokens",
        type=int,
        help="reply budget (default: measured on the teacher's replies; less is refused)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    p.add_argument(
        "--no-skills", action="store_true", help="train without a skill bank (ablation run)"
    )
    p.add_argument(
        "--max-prompt-tokens",
        type=int,
        help="prompt budget: the view and history shrink to fit it, nothing else is cut "
        "(default: 1536; avalon 3072; diplomacy 8192)",
    )
    p.add_argument("--lora-dropout", type=float, default=0.05)
    p.add_argument("--dtype", default="float32", help="base model dtype (e.g. bfloat16 on GPU)")
    p.add_argument("--device", default="cpu", help="where the model runs: cpu or cuda")
    p.add_argument(
        "--env-kwarg",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="env keyword (repeatable; VALUE read as JSON, else text), e.g. max_phases=4",
    )
    p.add_argument(
        "--train-opponents",
        help="avalon/diplomacy: agent for the other seats of training episodes "
        "(default: self-play, every seat the trained agent)",
    )
    p.add_argument("--train-opponent-llm", help="the training opponent's llm, e.g. openai:MODEL")
    p.add_argument("--train-opponent-base-url", help="the training opponent's server URL")
    p.add_argument(
        "--validation-opponents",
        default="scripted",
        help="avalon/diplomacy: fixed agent for the other seats in validation and evaluation",
    )
    p.add_argument(
        "--rollout-server",
        metavar="URL",
        help="OpenAI-compatible server serving the adapters by name (vLLM --enable-lora with "
        "VLLM_ALLOW_RUNTIME_LORA_UPDATING=True), e.g. http://127.0.0.1:8000/v1: rollouts, "
        "validation and evaluation play there, and adapters are pushed after each GRPO step",
    )
    p.add_argument(
        "--adapter-dir",
        type=Path,
        help="where pushed adapters are written, readable by the server "
        "(default RUN_DIR/served-adapters)",
    )
    p.add_argument(
        "--adapter-dir-on-server",
        metavar="PATH",
        help="the --adapter-dir folder's path as the server sees it (default: the same path)",
    )
    p.add_argument(
        "--stale-retries",
        type=int,
        default=1,
        help="times a reply from an older adapter version is asked again before the run stops",
    )
    p.add_argument(
        "--teacher-trajectories",
        nargs="*",
        default=(),
        help="MCAP files/folders of a stronger agent's runs, added to the cold-start data",
    )


def add_coevolve_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Mount ``coevolve`` on an ``add_subparsers()`` object; returns the new parser."""
    parser = subparsers.add_parser("coevolve", help=_HELP, description=_HELP)
    configure_coevolve_parser(parser)
    parser.set_defaults(_run=coevolve_command)
    return parser


def coevolve_command(args: argparse.Namespace) -> int:
    """Run ``cosplay coevolve``; returns the exit status (2 for a bad game or model)."""
    try:
        import torch  # optional `local` extra (torch), loaded on use
    except ImportError:
        print(
            "cosplay coevolve: needs the 'train' extra (pip install 'cosplay[train]')",
            file=sys.stderr,
        )
        return 2

    torch.set_num_threads(args.threads)
    grpo = {
        "lr": args.lr,
        "kl_coef": args.kl_coef,
        "epochs": args.epochs,
        "minibatch": args.minibatch,
    }
    opponent = {"llm": args.train_opponent_llm, "base_url": args.train_opponent_base_url}
    try:
        cfg = _build_config(
            args,
            grpo,
            env_kwargs=_env_kwargs(args.env_kwarg),
            train_opponents=args.train_opponents,
            train_opponent_options={k: v for k, v in opponent.items() if v is not None},
            validation_opponents=args.validation_opponents,
        )
        summary = coevolve(cfg, log=lambda line: print(line, file=sys.stderr))
    except (KeyError, ValueError, FileNotFoundError) as exc:
        print(f"cosplay coevolve: {exc}", file=sys.stderr)
        return 2
    except RolloutServerError as exc:
        print(f"cosplay coevolve: rollout server: {exc}", file=sys.stderr)
        return 1
    print(json.dumps(summary, indent=1, default=float))
    return 0


def _env_kwargs(pairs: list[str]) -> dict[str, Any]:
    """``["max_phases=4", ...]`` as keyword arguments (values read as JSON, else text)."""
    out: dict[str, Any] = {}
    for pair in pairs:
        key, sep, raw = pair.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"--env-kwarg {pair!r}: expected KEY=VALUE, e.g. max_phases=4")
        try:
            out[key.strip()] = json.loads(raw)
        except json.JSONDecodeError:
            out[key.strip()] = raw
    return out


def _build_config(args: argparse.Namespace, grpo: dict[str, Any], **extra: Any) -> CoevolveConfig:
    """The run's config from the parsed arguments (``extra``: the multi-player settings)."""
    return CoevolveConfig(
        game=args.game,
        run_dir=args.run_dir or Path(f"runs/coevolve-{args.game}"),
        model=args.model,
        iterations=args.iterations,
        episodes_per_iteration=args.episodes_per_iteration,
        checkpoint_interval=args.checkpoint_interval,
        group_size=args.group_size,
        group_states=args.group_states,
        lookahead=args.lookahead,
        max_steps=args.max_steps,
        adapters=AdapterMap.merged() if args.adapters == "merged" else DEFAULT_ADAPTERS,
        bank_window=args.bank_window,
        validation_seeds=args.validation_seeds,
        eval_seeds=args.eval_seeds,
        sft_episodes=args.sft_episodes,
        sft_epochs=args.sft_epochs,
        sft_decision_weight=args.sft_decision_weight,
        bank_sft_episodes=args.bank_sft_episodes,
        seed=args.seed,
        lora=LoraSettings(r=args.lora_r, alpha=args.lora_alpha, dropout=args.lora_dropout),
        teacher_trajectories=tuple(args.teacher_trajectories),
        dtype=args.dtype,
        device=args.device,
        grpo={k: v for k, v in grpo.items() if v is not None},
        max_new_tokens=args.max_new_tokens,
        max_prompt_tokens=args.max_prompt_tokens,
        skills=not args.no_skills,
        rollout_server=args.rollout_server,
        adapter_dir=args.adapter_dir,
        adapter_dir_on_server=args.adapter_dir_on_server,
        stale_retries=args.stale_retries,
        **extra,
    )


_ABLATE_HELP = "evaluate the paper's ablation rows of a finished coevolve run via the harness"


def configure_ablations_parser(p: argparse.ArgumentParser) -> None:
    """Add the ``ablations`` arguments to ``p``."""
    p.add_argument("run_dir", type=Path, help="a finished 'cosplay coevolve' run folder")
    p.add_argument("--no-skills-run", type=Path, default=None, help="a 'coevolve --no-skills' run")
    p.add_argument(
        "--merged-run", type=Path, default=None, help="a 'coevolve --adapters merged' run"
    )
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads")


def ablations_command(args: argparse.Namespace) -> int:
    """Run ``cosplay ablations RUN_DIR``: seven rows x evaluation seeds, then the table."""
    try:
        import torch  # optional `local` extra (torch), loaded on use
    except ImportError:
        print("cosplay ablations: needs the 'train' extra", file=sys.stderr)
        return 2

    torch.set_num_threads(args.threads)
    try:
        run_ablations(args.run_dir, args.no_skills_run, log=print, merged_run=args.merged_run)
    except (KeyError, ValueError, FileNotFoundError) as exc:
        print(f"cosplay ablations: {exc}", file=sys.stderr)
        return 2
    return 0


#: ``(name, help, configure, run)`` of each subcommand this module adds to ``cosplay``.
SUBCOMMANDS = (
    ("coevolve", _HELP, configure_coevolve_parser, coevolve_command),
    ("ablations", _ABLATE_HELP, configure_ablations_parser, ablations_command),
)
