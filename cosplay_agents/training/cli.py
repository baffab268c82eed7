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
from cosplay_agents.core.config_flags import Flags
from cosplay_agents.core.seeding import seeds_argument
from cosplay_agents.training.evaluate.ablation import run_ablations
from cosplay_agents.training.loop import CoevolveConfig, coevolve
from cosplay_agents.training.optim.adapters import LoraSettings
from cosplay_agents.training.optim.grpo_config import GRPOConfig
from cosplay_agents.training.rollout.served_chat import RolloutServerError

__all__ = ["add_coevolve_parser", "coevolve_command", "configure_coevolve_parser"]

_HELP = "co-evolve the decision agent's adapter and the skill bank on one game (GRPO + LoRA)"


#: ``CoevolveConfig``'s flags: one per field, read from the field (``--group-size`` from
#: ``group_size: int = 4`` and its documentation). Left out: the settings the flags below build
#: (``lora``, ``adapters``, ``grpo``, ``env_kwargs``, ``train_opponent_options``) and two that
#: ``cosplay coevolve`` has never exposed (``max_view_chars``, ``bank_groups``).
_RUN_FLAGS = Flags(
    CoevolveConfig,
    exclude=(
        "lora",
        "adapters",
        "grpo",
        "env_kwargs",
        "train_opponent_options",
        "max_view_chars",
        "bank_groups",
    ),  # fmt: skip
    unset={"run_dir": "runs/coevolve-GAME"},
    parsers={"validation_seeds": seeds_argument, "eval_seeds": seeds_argument},
)
#: ``--lora-r``, ``--lora-alpha``, ``--lora-dropout``: the adapters' shape.
_LORA_FLAGS = Flags(LoraSettings, prefix="lora_", only=("r", "alpha", "dropout"))
#: ``--lr``, ``--kl-coef``, ``--epochs``, ``--minibatch``: overrides of the game's Table 4 row.
_GRPO_OVERRIDES = ("lr", "kl_coef", "epochs", "minibatch")
_GRPO_FLAGS = Flags(
    GRPOConfig, only=_GRPO_OVERRIDES, unset=dict.fromkeys(_GRPO_OVERRIDES, "Table 4")
)
#: ``--train-opponent-KEY``: the keys of ``CoevolveConfig.train_opponent_options``.
_OPPONENT_OPTIONS = {
    "llm": "the training opponent's llm, e.g. openai:MODEL",
    "base_url": "the training opponent's server URL",
}


def configure_coevolve_parser(p: argparse.ArgumentParser) -> None:
    """Add the ``coevolve`` arguments to ``p``: the config's fields, then what builds the rest."""
    _RUN_FLAGS.add_to(p)
    _LORA_FLAGS.add_to(p)
    _GRPO_FLAGS.add_to(p)
    p.add_argument(
        "--adapters",
        choices=("separate", "merged"),
        default="separate",
        help="one LoRA adapter per function (the paper's five) or one merged adapter",
    )
    p.add_argument(
        "--env-kwarg",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="env keyword (repeatable; VALUE read as JSON, else text), e.g. max_phases=4",
    )
    for key, text in _OPPONENT_OPTIONS.items():
        p.add_argument(f"--train-opponent-{key.replace('_', '-')}", help=text)
    _add_threads(p)


def _add_threads(p: argparse.ArgumentParser) -> None:
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads")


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
    try:
        cfg = _build_config(args)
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


def _build_config(args: argparse.Namespace, grpo: dict[str, Any] | None = None) -> CoevolveConfig:
    """The run's config from the parsed arguments (``grpo``: overrides in place of the flags').

    Raises:
        ValueError: a bad ``--env-kwarg``, or settings the config refuses.
    """
    fields = _RUN_FLAGS.values(args)
    fields["run_dir"] = fields["run_dir"] or Path(f"runs/coevolve-{args.game}")
    overrides = _GRPO_FLAGS.values(args) if grpo is None else grpo
    opponent = {key: getattr(args, f"train_opponent_{key}") for key in _OPPONENT_OPTIONS}
    return CoevolveConfig(
        **fields,
        lora=LoraSettings(**_LORA_FLAGS.values(args)),
        adapters=AdapterMap.merged() if args.adapters == "merged" else DEFAULT_ADAPTERS,
        grpo={k: v for k, v in overrides.items() if v is not None},
        env_kwargs=_env_kwargs(args.env_kwarg),
        train_opponent_options={k: v for k, v in opponent.items() if v is not None},
    )


_ABLATE_HELP = "evaluate the paper's ablation rows of a finished coevolve run via the harness"


def configure_ablations_parser(p: argparse.ArgumentParser) -> None:
    """Add the ``ablations`` arguments to ``p``."""
    p.add_argument("run_dir", type=Path, help="a finished 'cosplay coevolve' run folder")
    p.add_argument("--no-skills-run", type=Path, default=None, help="a 'coevolve --no-skills' run")
    p.add_argument(
        "--merged-run", type=Path, default=None, help="a 'coevolve --adapters merged' run"
    )
    _add_threads(p)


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
