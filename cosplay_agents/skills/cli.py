"""``cosplay skills BANK``: inspect (and optionally update) a skill bank from the command line.

Prints the bank's reusability row (the paper's Table 3 columns) and its growth over updates;
``--plot PATH`` also writes the growth plot; ``--update RUN_DIR`` first runs the skill-bank
agent over every trajectory under ``RUN_DIR`` and saves the bank (created if missing).

The main CLI (:mod:`cosplay_agents.cli`) imports this module as a plug-in; importing it
registers the subcommand there. :func:`add_skills_parser` and :func:`skills_command` also let
any other argparse program mount it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from cosplay_agents.core.trajectory import iter_trajectories
from cosplay_agents.skills.bank import BankFormatError, SkillBank
from cosplay_agents.skills.pipeline import SkillBankAgent
from cosplay_agents.skills.stats import growth_table, plot_growth, reusability_table

__all__ = ["add_skills_parser", "configure_skills_parser", "skills_command"]

_HELP = "show a skill bank's reusability table and growth (optionally update it first)"


def configure_skills_parser(parser: argparse.ArgumentParser) -> None:
    """Add the ``skills`` arguments to ``parser``."""
    parser.add_argument("bank", type=Path, help="skill bank JSON file")
    parser.add_argument("--plot", type=Path, default=None, help="write the growth plot here")
    parser.add_argument(
        "--update",
        type=Path,
        default=None,
        metavar="RUN_DIR",
        help="first update the bank from every .mcap trajectory under RUN_DIR, then save it",
    )
    parser.add_argument(
        "--game",
        default=None,
        help="with --update: use only this game's trajectories (default: the bank's game; "
        "required when RUN_DIR holds several games and the bank is new)",
    )
    parser.add_argument("--skills", action="store_true", help="also list the active skills")


def _game_trajectories(run_dir: Path, game: str) -> list[Any]:
    """The trajectories of ``game`` under ``run_dir``; a bank is per game, never mixed.

    With ``game`` empty, the run must hold exactly one game.

    Raises:
        ValueError: ``game`` is empty and the run holds several games, or none match.
    """
    found = [t for t in iter_trajectories(run_dir) if not game or t.game == game]
    games = sorted({t.game for t in found})
    if not found:
        raise ValueError(f"no trajectories{f' of game {game!r}' if game else ''} under {run_dir}")
    if len(games) > 1:
        raise ValueError(f"{run_dir} holds several games ({', '.join(games)}); pass --game")
    return found


def add_skills_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Mount ``skills`` on an ``add_subparsers()`` object; returns the new parser."""
    parser = subparsers.add_parser("skills", help=_HELP, description=_HELP)
    configure_skills_parser(parser)
    parser.set_defaults(_run=skills_command)
    return parser


def skills_command(args: argparse.Namespace) -> int:
    """Run ``cosplay skills``; returns the exit status (2 for an unreadable bank)."""
    path: Path = args.bank
    try:
        if args.update is not None:
            bank = SkillBank.load(path) if path.exists() else SkillBank()
            if args.game and bank.game and args.game != bank.game:
                raise ValueError(f"{path} is the bank of {bank.game!r}, not {args.game!r}")
            trajectories = _game_trajectories(args.update, args.game or bank.game)
            report = SkillBankAgent(bank).update(trajectories)
            bank.save(path)
            print(f"updated {path}: {report.summary()}")
        else:
            bank = SkillBank.load(path)
    except (BankFormatError, FileNotFoundError, ValueError) as err:
        print(f"cosplay skills: {err}", file=sys.stderr)
        return 2
    print(reusability_table([bank]))
    print()
    print(growth_table(bank) if bank.growth else "(no updates recorded)")
    if args.skills:
        print()
        for skill in bank.active_skills():
            print(
                f"{skill.skill_id} v{skill.version} [{skill.category}] {skill.name}: "
                f"{len(skill.instances)} instances, pass {skill.contract.pass_rate:.2f}; "
                f"{skill.protocol.summary}"
            )
    if args.plot is not None:
        print(f"growth plot: {plot_growth(bank, args.plot)}")
    return 0


#: ``(name, help, configure, run)`` of each subcommand this module adds to ``cosplay``.
SUBCOMMANDS = (("skills", _HELP, configure_skills_parser, skills_command),)
