"""The benchmark harness: suites, concurrent episodes, records, statistics, tables, plots.

The one place in the project that runs episodes (training collects rollouts through it)::

    from cosplay_agents.harness import load_suite, run_suite, build_report

    summary = run_suite(load_suite("smoke"), "runs/smoke")
    print(build_report("runs/smoke").markdown())

    # the same episodes as Ray tasks on a cluster (pip install 'cosplay[ray]')
    run_suite(load_suite("smoke"), "runs/smoke", executor=RayExecutor(address="auto"))

Agents are named in suites; register new ones with :func:`register_agent`.
"""

from cosplay_agents.core.seeding import derive_seed
from cosplay_agents.harness.agents import make_agent, register_agent
from cosplay_agents.harness.games import GAMES, GameSpec, game_spec
from cosplay_agents.harness.opponents import OpponentSpec
from cosplay_agents.harness.report.build import Report, build_report, build_tables
from cosplay_agents.harness.report.stats import Summary, bootstrap_ci, summarize, t_ci, wilson_ci
from cosplay_agents.harness.run.episode_run import without_timings
from cosplay_agents.harness.run.ray_executor import RayExecutor
from cosplay_agents.harness.run.runner import RunSummary, arun_suite, run_episode, run_suite
from cosplay_agents.harness.suite.load import (
    EpisodeSpec,
    Suite,
    SuiteError,
    load_suite,
    parse_suite,
)

__all__ = [
    "GAMES",
    "EpisodeSpec",
    "GameSpec",
    "OpponentSpec",
    "RayExecutor",
    "Report",
    "RunSummary",
    "Suite",
    "SuiteError",
    "Summary",
    "arun_suite",
    "bootstrap_ci",
    "build_report",
    "build_tables",
    "derive_seed",
    "game_spec",
    "load_suite",
    "make_agent",
    "parse_suite",
    "register_agent",
    "run_episode",
    "run_suite",
    "summarize",
    "t_ci",
    "wilson_ci",
    "without_timings",
]
