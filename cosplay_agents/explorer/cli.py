"""``cosplay explore`` and ``cosplay compare``: the explorer's two subcommands.

The main CLI (:mod:`cosplay_agents.cli`) registers the :data:`SUBCOMMANDS` tuples; nothing
else imports this package, which sits above the harness (it reads run folders, never runs
episodes, except to replay one for its frames).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cosplay_agents.explorer.compare import METRICS, compare_runs
from cosplay_agents.explorer.compare_text import render_comparison
from cosplay_agents.explorer.runs import load_run
from cosplay_agents.explorer.serve import serve
from cosplay_agents.explorer.site import SiteError, build_site

__all__ = [
    "SUBCOMMANDS",
    "compare_command",
    "configure_compare",
    "configure_explore",
    "explore_command",
]

_EXPLORE_HELP = "write a static web page to read a run: tables, episodes, the skill bank"
_COMPARE_HELP = "paired differences between runs on shared episodes (game, seat, seed), with CIs"


def configure_explore(parser: argparse.ArgumentParser) -> None:
    """Add the ``explore`` arguments to ``parser``."""
    parser.add_argument("run_dir", type=Path, help="a run folder (cosplay bench or coevolve)")
    parser.add_argument("--out", type=Path, help="where the site goes (default RUN_DIR/explorer)")
    parser.add_argument(
        "--compare",
        action="append",
        type=Path,
        default=[],
        metavar="RUN",
        help="another run to compare with (repeatable): the site gets a comparison view",
    )
    parser.add_argument(
        "--no-frames", action="store_true", help="do not replay episodes for their frames"
    )
    parser.add_argument("--bootstrap", action="store_true", help="bootstrap CIs instead of t")
    parser.add_argument(
        "--serve", action="store_true", help="then serve the site on 127.0.0.1 until Ctrl-C"
    )
    parser.add_argument("--port", type=int, default=8000, help="port of --serve (0: any free)")


def explore_command(args: argparse.Namespace) -> int:
    """Run ``cosplay explore``; returns the exit status (2 for a folder it cannot use)."""
    try:
        result = build_site(
            args.run_dir,
            args.out,
            compare=args.compare,
            frames=not args.no_frames,
            method="bootstrap" if args.bootstrap else "t",
            progress=lambda message: print(f"cosplay explore: {message}", file=sys.stderr),
        )
    except (FileNotFoundError, SiteError) as exc:
        print(f"cosplay explore: {exc}", file=sys.stderr)
        return 2
    for note in result.notes:
        print(f"cosplay explore: {note}", file=sys.stderr)
    index = result.out / "index.html"
    print(
        f"{index}: {result.episodes} episode(s), {result.banks} skill bank(s), "
        f"{result.frames} frame(s); open it in a browser"
    )
    if args.serve:
        return serve(result.out, args.port, sys.stdout)
    return 0


def configure_compare(parser: argparse.ArgumentParser) -> None:
    """Add the ``compare`` arguments to ``parser``."""
    parser.add_argument(
        "runs",
        nargs="+",
        type=Path,
        metavar="RUN",
        help="run folders; each is compared with the first",
    )
    parser.add_argument(
        "--metric",
        choices=METRICS,
        default="table",
        help="what is compared per episode: the table's metric (reward, win %%, supply "
        "centres), or the record's return, score or length",
    )
    parser.add_argument("--bootstrap", action="store_true", help="bootstrap CIs instead of t")


def compare_command(args: argparse.Namespace) -> int:
    """Run ``cosplay compare``; returns the exit status (2 for fewer than two run folders)."""
    if len(args.runs) < 2:
        print("cosplay compare: give at least two run folders", file=sys.stderr)
        return 2
    try:
        runs = [load_run(path) for path in args.runs]
    except FileNotFoundError as exc:
        print(f"cosplay compare: {exc}", file=sys.stderr)
        return 2
    method = "bootstrap" if args.bootstrap else "t"
    parts = [
        render_comparison(compare_runs(runs[0], other, args.metric, method)) for other in runs[1:]
    ]
    print("\n".join(parts), end="")
    return 0


#: ``(name, help, configure, run)`` of each subcommand this package adds to ``cosplay``.
SUBCOMMANDS = (
    ("explore", _EXPLORE_HELP, configure_explore, explore_command),
    ("compare", _COMPARE_HELP, configure_compare, compare_command),
)
