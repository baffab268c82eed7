"""The ``cosplay`` command line: ``bench``, ``report``, ``replay``, ``play`` (and plug-ins).

Each subcommand is one ``configure(parser)`` function plus one handler ``run(args) -> int``,
registered with :func:`register_subcommand`. The packages that own the other commands
(``skills``, ``coevolve``, ``ablations``) list theirs in a ``SUBCOMMANDS`` tuple, which this
module (the top of the import graph) registers; torch is imported only by the handlers that
train or run a local model.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from cosplay_agents.core.seeding import seeds_argument
from cosplay_agents.explorer import cli as explorer_cli
from cosplay_agents.harness.games import availability, game_spec
from cosplay_agents.harness.interactive import play, replay
from cosplay_agents.harness.opponents import OpponentSpec
from cosplay_agents.harness.report.aggregate import MissingStatsExtra
from cosplay_agents.harness.report.build import build_report
from cosplay_agents.harness.report.tables import to_csv, to_latex
from cosplay_agents.harness.run import executor_flags
from cosplay_agents.harness.run.progress import make_progress
from cosplay_agents.harness.run.records import trajectory_path
from cosplay_agents.harness.run.runner import run_suite
from cosplay_agents.harness.suite.load import Suite, SuiteError, load_suite
from cosplay_agents.harness.suite.overrides import (
    label_checkpoint_rows,
    label_llm_rows,
    merge_options,
)
from cosplay_agents.llm.preflight import PreflightError
from cosplay_agents.skills import cli as skills_cli
from cosplay_agents.training import cli as training_cli
from cosplay_agents.training.evaluate import retention as retention_cli

__all__ = ["build_parser", "main", "register_subcommand"]


@dataclass(frozen=True)
class _Subcommand:
    help: str
    configure: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


_SUBCOMMANDS: dict[str, _Subcommand] = {}


def register_subcommand(
    name: str,
    help: str,
    configure: Callable[[argparse.ArgumentParser], None],
    run: Callable[[argparse.Namespace], int],
) -> None:
    """Add ``cosplay NAME``: ``configure`` adds its arguments, ``run`` executes it."""
    _SUBCOMMANDS[name] = _Subcommand(help, configure, run)


def _csv_list(text: str) -> list[str]:
    return [part.strip() for part in text.split(",") if part.strip()]


def _configure_bench(p: argparse.ArgumentParser) -> None:
    p.add_argument("--suite", default="default", help="preset (smoke, default, paper) or TOML path")
    p.add_argument("--run-dir", help="output folder (default: runs/<suite name>)")
    p.add_argument("--agents", type=_csv_list, help="comma-separated agents under test")
    p.add_argument("--games", type=_csv_list, help="comma-separated games (subset of the suite)")
    p.add_argument("--episodes", type=int, help="episodes per game (per seat in social games)")
    p.add_argument("--seeds", type=seeds_argument, help="explicit seeds, e.g. 0-15 or 3,5,8")
    p.add_argument("--seed-start", type=int, help="first seed (with --episodes)")
    p.add_argument("--concurrency", type=int, help="episodes in flight")
    p.add_argument("--max-steps", type=int, help="override the step cap of every game")
    p.add_argument("--no-trajectories", action="store_true", help="skip the MCAP files")
    llm = p.add_argument_group(
        "cosplay agent", "backend of every 'cosplay' agent entry (e.g. --agents cosplay)"
    )
    llm.add_argument(
        "--llm",
        metavar="SPEC",
        help="smollm2 (embedded), local:PATH, openai:MODEL (with --base-url), fake",
    )
    llm.add_argument("--base-url", metavar="URL", help="OpenAI-compatible server for openai:MODEL")
    llm.add_argument(
        "--api-key-env",
        metavar="NAME",
        help="environment variable holding the server's key (default: none is sent); keys are "
        "never taken on the command line",
    )
    llm.add_argument(
        "--checkpoint",
        metavar="NAME|PATH",
        help="play a trained agent: a packaged checkpoint (tetris) or a checkpoint folder; "
        "its rows play only its game",
    )
    _llm_transport_flags(llm, "")
    _configure_opponents(p, default=None)
    p.add_argument("--retry-failed", action="store_true", help="rerun episodes recorded as failed")
    _configure_report_options(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    executor_flags.add_executor_arguments(p)


def _llm_transport_flags(group: argparse._ArgumentGroup, prefix: str) -> None:
    """``--[opponent-]llm-timeout`` and ``--[opponent-]llm-retries`` (HTTP backends)."""
    group.add_argument(
        f"--{prefix}llm-timeout",
        type=float,
        metavar="SECONDS",
        help="seconds one request to the server may take (default 60)",
    )
    group.add_argument(
        f"--{prefix}llm-retries",
        type=int,
        metavar="N",
        help="retries of a timeout, refused connection, 429 or 5xx (default 4)",
    )


def _configure_opponents(p: argparse.ArgumentParser, default: str | None) -> None:
    """``--opponents`` and the flags setting the opponent agent's backend (bench and play)."""
    group = p.add_argument_group(
        "opponents", "the agent filling the other seats of avalon/diplomacy, and its backend"
    )
    group.add_argument(
        "--opponents",
        metavar="AGENT",
        default=default,
        help="agent name (scripted, random, cosplay, package.module:Class)"
        + (f"; default {default}" if default else "; default: the suite's"),
    )
    group.add_argument(
        "--opponent-llm", metavar="SPEC", help="the opponent's llm option, e.g. openai:MODEL"
    )
    group.add_argument(
        "--opponent-base-url", metavar="URL", help="OpenAI-compatible server of the opponent"
    )
    group.add_argument(
        "--opponent-api-key-env",
        metavar="NAME",
        help="environment variable holding the opponent server's key",
    )
    _llm_transport_flags(group, "opponent-")


def _opponent_options(args: argparse.Namespace) -> dict[str, str]:
    """The ``--opponent-*`` flags given, as the opponent agent's options."""
    flags = (
        ("llm", args.opponent_llm),
        ("base_url", args.opponent_base_url),
        ("api_key_env", args.opponent_api_key_env),
        ("llm_timeout", args.opponent_llm_timeout),
        ("llm_retries", args.opponent_llm_retries),
    )
    return {key: value for key, value in flags if value is not None}


def _configure_report_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--bootstrap", action="store_true", help="bootstrap CIs instead of Student t")
    p.add_argument("--no-plots", action="store_true", help="skip the matplotlib figures")
    p.add_argument(
        "--bank",
        action="append",
        metavar="PATH",
        help="skill bank to add to the reusability table (repeatable; default RUN_DIR/skills/*)",
    )


def _agent_llm_options(args: argparse.Namespace) -> dict[str, str | float | int]:
    """The ``--llm`` / ``--base-url`` / ``--api-key-env`` / ``--llm-*`` flags given, as options."""
    flags = (
        ("llm", args.llm),
        ("base_url", args.base_url),
        ("api_key_env", args.api_key_env),
        ("llm_timeout", args.llm_timeout),
        ("llm_retries", args.llm_retries),
        ("checkpoint", getattr(args, "checkpoint", None)),
    )
    return {key: value for key, value in flags if value is not None}


def _bench_suite(args: argparse.Namespace) -> Suite:
    """The suite ``cosplay bench`` runs: the named one, the flags applied, moved rows renamed.

    Raises:
        SuiteError: the suite or a flag is invalid, naming the flag.
    """
    llm_options = _agent_llm_options(args)
    loaded = load_suite(args.suite)
    suite = loaded.override(
        agents=args.agents,
        games=args.games,
        episodes=args.episodes,
        seeds=args.seeds,
        seed_start=args.seed_start,
        concurrency=args.concurrency,
        opponents=args.opponents,
        max_steps=args.max_steps,
        trajectories=False if args.no_trajectories else None,
        agent_options={"cosplay": llm_options} if llm_options else None,
        opponent_options=_opponent_options(args),
    )
    if args.llm is not None:
        suite = replace(suite, agents=label_llm_rows(suite.agents, loaded.agents, args.llm))
    if args.checkpoint is not None:
        labelled = label_checkpoint_rows(suite.agents, loaded.agents, args.checkpoint)
        suite = replace(suite, agents=labelled)
    return suite


def _run_bench(args: argparse.Namespace) -> int:
    try:
        suite = _bench_suite(args)
    except SuiteError as exc:
        print(f"cosplay bench: {exc}", file=sys.stderr)
        return 2
    run_dir = args.run_dir or f"runs/{suite.name}"
    progress = make_progress(quiet=True if args.quiet else None)
    try:
        summary = run_suite(suite, run_dir, retry_failed=args.retry_failed, progress=progress,
                            executor=executor_flags.executor_from_args(args))  # fmt: skip
    # the server is down or misconfigured, or Ray is missing or unreachable: no episode started
    except (PreflightError, executor_flags.RayExecutorError) as exc:
        print(f"cosplay bench: {exc}", file=sys.stderr)
        return 2
    finally:
        _close_llm_backends()
    report = build_report(
        run_dir,
        method="bootstrap" if args.bootstrap else "t",
        plots=not args.no_plots,
        banks=args.bank,
    )
    print(report.markdown())
    print(
        f"{summary.ran} episode(s) run, {summary.resumed} already done, {summary.failed} failed; "
        f"results in {run_dir}/report",
        file=sys.stderr,
    )
    return 1 if summary.failed else 0


def _close_llm_backends() -> None:
    """Close the decision agent's shared backends, if a run built any (fake servers, pools)."""
    factory = sys.modules.get("cosplay_agents.decision.factory")
    if factory is not None:
        factory.close_shared_backends()


def _configure_report(p: argparse.ArgumentParser) -> None:
    p.add_argument("run_dir", help="a folder written by cosplay bench")
    p.add_argument("--format", choices=("md", "csv", "tex"), default="md", help="what to print")
    _configure_report_options(p)
    p.add_argument(
        "--aggregate",
        action="store_true",
        help="add the IQM across games and performance profiles (needs cosplay[stats])",
    )


def _run_report(args: argparse.Namespace) -> int:
    try:
        report = build_report(
            args.run_dir,
            method="bootstrap" if args.bootstrap else "t",
            plots=not args.no_plots,
            banks=args.bank,
            aggregate=args.aggregate,
        )
    except (FileNotFoundError, MissingStatsExtra) as exc:
        print(f"cosplay report: {exc}", file=sys.stderr)
        return 2
    for line in report.bad_records:
        print(f"cosplay report: {line}", file=sys.stderr)
    if args.format == "md":
        print(report.markdown())
    else:
        render = to_csv if args.format == "csv" else to_latex
        print("\n".join(render(t) for t in report.tables.values() if t.rows))
    return 0


def _configure_replay(p: argparse.ArgumentParser) -> None:
    p.add_argument("path", help="an episode's .mcap file, or a run folder (with --episode)")
    p.add_argument("--episode", help="episode id inside a run folder")
    p.add_argument("--seat", help="show only this seat's decisions")
    p.add_argument("--no-text", action="store_true", help="actions and rewards only")


def _run_replay(args: argparse.Namespace) -> int:
    path = Path(args.path)
    if path.is_dir():
        if not args.episode:
            print("cosplay replay: give --episode ID with a run folder", file=sys.stderr)
            return 2
        path = trajectory_path(path, args.episode)
    if not path.is_file():
        print(f"cosplay replay: no such trajectory: {path}", file=sys.stderr)
        return 2
    return replay(path, sys.stdout, seat=args.seat, text=not args.no_text)


def _configure_play(p: argparse.ArgumentParser) -> None:
    p.add_argument("game", help="2048, tetris, candy, mario, avalon or diplomacy")
    p.add_argument("--seed", type=int, default=0, help="env seed")
    p.add_argument("--seat", help="your seat in avalon/diplomacy (default: the first)")
    _configure_opponents(p, default="scripted")


def _run_play(args: argparse.Namespace) -> int:
    try:
        spec = game_spec(args.game)
    except ValueError as exc:
        print(f"cosplay play: {exc}", file=sys.stderr)
        return 2
    reason = availability(spec)
    if reason is not None:
        print(f"cosplay play: {spec.key} cannot run here: {reason}", file=sys.stderr)
        return 2
    try:
        extra = _opponent_options(args)
        options = merge_options(args.opponents, {}, extra, "opponent-", "--opponents")
    except SuiteError as exc:
        print(f"cosplay play: {exc}", file=sys.stderr)
        return 2
    try:
        return play(
            spec,
            seed=args.seed,
            seat=args.seat,
            opponents=OpponentSpec(args.opponents, options),
            inp=sys.stdin,
            out=sys.stdout,
            err=sys.stderr,
        )
    finally:
        _close_llm_backends()


register_subcommand(
    "bench", "run a benchmark suite and print its tables", _configure_bench, _run_bench
)
register_subcommand(
    "report", "rebuild tables and plots from a run folder", _configure_report, _run_report
)
register_subcommand("replay", "print an episode from its MCAP file", _configure_replay, _run_replay)
register_subcommand(
    "play", "play a game in the terminal, seeing the agent's text", _configure_play, _run_play
)
for _command in (
    *skills_cli.SUBCOMMANDS,
    *training_cli.SUBCOMMANDS,
    *retention_cli.SUBCOMMANDS,
    *explorer_cli.SUBCOMMANDS,
):
    register_subcommand(*_command)


def _installed_version() -> str:
    """The version of the installed ``cosplay`` distribution, as a bug report should quote it.

    Read from the package metadata rather than a constant in the source, so it cannot drift
    from what ``pip`` installed; a source tree run without installing says so.
    """
    try:
        return version("cosplay")
    except PackageNotFoundError:
        return "unknown (not installed)"


def build_parser() -> argparse.ArgumentParser:
    """The full parser, with every registered subcommand."""
    parser = argparse.ArgumentParser(
        prog="cosplay", description="Benchmark, report, replay and play the COS-PLAY games."
    )
    parser.add_argument("--version", action="version", version=f"cosplay {_installed_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, command in _SUBCOMMANDS.items():
        p = sub.add_parser(name, help=command.help, description=command.help)
        command.configure(p)
        p.set_defaults(_run=command.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``cosplay`` console script; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        return int(args._run(args))
    except BrokenPipeError:  # `cosplay replay ... | head`: the reader left, not an error
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
