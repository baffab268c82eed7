"""Run a suite: episodes in flight concurrently, each written to disk the moment it ends.

Resume is by file: an episode whose record exists with the same fingerprint is skipped, so
rerunning the same command finishes what is missing and never duplicates an episode. A record
with another fingerprint (the suite changed under the same episode id) is rerun and
overwritten. An episode whose policy or env raises gets a ``failed`` record with the error and
the run goes on.

LLM policies report their token usage and latency through ``drain_usage()``; the runner puts
it into the record per seat (``usage``), never into env infos or trajectories, since
latencies are clock readings. Opponents are agents with options too: the record names each
one with its model (``opponent_agents``) and totals their fallbacks (``opponent_fallbacks``),
so a result is never read without knowing whom it was measured against and whether that
opponent really played or mostly fell back to its deterministic default. An agent that
cannot run here (a local model without its extra) is skipped like a game without its extra:
loudly, in ``skipped.json`` as ``agent <label>``; a game whose opponent cannot run here is
skipped with that reason.

Before the first episode, each agent and opponent whose registration has a preflight (the
decision agent on an ``openai:MODEL`` server) is checked once: a server that is down or
serves another model is one error, not a run of failed episodes. Each record's ``llm`` says
what every HTTP backend did for the episode (calls, requests, retries, faults by kind,
constraint verdicts, fallbacks, model mismatches).

Memory stays flat in the number of episodes: specs are generated lazily, results go straight
to disk, and only per-(agent, game) running sums are kept.
"""

from __future__ import annotations

import asyncio
import json
import sys
import time
import traceback
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosplay_agents.core.loops import close_loop_resources
from cosplay_agents.core.seeding import derive_seed
from cosplay_agents.core.trajectory import Trajectory, write_mcap
from cosplay_agents.harness.agents import agent_availability, agent_preflight, make_agent
from cosplay_agents.harness.episode import make_env, play_aec, play_gym
from cosplay_agents.harness.games import availability, game_spec
from cosplay_agents.harness.progress import NullProgress, Progress
from cosplay_agents.harness.records import (
    RECORD_VERSION,
    BadRecord,
    check_trajectory,
    move_aside,
    read_record,
    record_path,
    trajectory_path,
    write_json_atomic,
)
from cosplay_agents.harness.secrets import public_options, redact_text
from cosplay_agents.harness.suite import EpisodeSpec, Suite
from cosplay_agents.llm.stats import close_ledger, open_ledger

__all__ = ["RunSummary", "arun_suite", "run_episode", "run_suite"]


@dataclass
class RunSummary:
    """Counts of one invocation (the results themselves are on disk)."""

    total: int = 0
    resumed: int = 0
    ran: int = 0
    failed: int = 0
    stale: int = 0
    skipped_games: dict[str, str] = field(default_factory=dict)
    skipped_agents: dict[str, str] = field(default_factory=dict)


def _spec_header(spec: EpisodeSpec) -> dict[str, Any]:
    return {
        "version": RECORD_VERSION,
        "episode_id": spec.episode_id,
        "fingerprint": spec.fingerprint(),
        "suite": spec.suite,
        "agent": spec.agent,
        "agent_name": spec.agent_name,
        # refused at suite load; an agent built from Python code may still carry a key
        "agent_options": public_options(spec.agent_options),
        "game": spec.game,
        "seat": spec.seat,
        "seed": spec.seed,
        "policy_seed": spec.policy_seed,
        "opponents": {seat: o.name for seat, o in spec.opponents.items()},
        "opponent_agents": {seat: o.describe() for seat, o in spec.opponents.items()},
        "max_steps": spec.max_steps,
    }


async def run_episode(spec: EpisodeSpec, run_dir: str | Path, trajectories: bool = True) -> dict:
    """Play one episode, write its trajectory then its record, and return the record."""
    game = game_spec(spec.game)
    record = _spec_header(spec)
    started = time.perf_counter()
    result = None
    policies: dict[str, Any] = {}
    ledger, token = open_ledger()  # what the HTTP backends did for this episode
    try:
        seat_policy = make_agent(spec.agent_name, spec.game, spec.policy_seed, spec.agent_options)
        policies[spec.seat] = seat_policy
        for seat, opponent in spec.opponents.items():
            seed = derive_seed(spec.seed, seat)
            policies[seat] = make_agent(opponent.name, spec.game, seed, opponent.options)
        for seat, policy in policies.items():  # the seat under test: derive_seed == policy_seed
            policy.reset(seed=derive_seed(spec.seed, seat))
        env = make_env(game, spec.max_steps if game.kind == "gym" else None, spec.env_kwargs)
        try:
            if game.kind == "gym":
                result = await play_gym(env, seat_policy, spec.seed, spec.seat)
            else:
                result = await play_aec(env, policies, spec.seed, spec.max_steps)
        finally:
            env.close()
    except Exception as exc:  # a failing policy or env must not stop the run
        record.update(
            status="failed",
            # an exception message may quote a URL or header; keys never reach the record
            error=redact_text(f"{type(exc).__name__}: {exc}"),
            traceback=redact_text("".join(traceback.format_exception(exc))[-4000:]),
        )
    else:
        seat_return = result.returns[spec.seat]
        final = result.final_info.get(spec.seat, {})
        record.update(
            status="ok",
            error=None,
            **{"return": seat_return},
            returns=result.returns,
            length=result.decisions[spec.seat],
            total_steps=len(result.steps),
            score=final.get("score"),
            rewards=result.rewards[spec.seat],
            terminated=result.terminated,
            truncated=result.truncated,
            illegal_actions=result.illegal.get(spec.seat, 0),
            outcome=game.outcome(final, seat_return),
        )
        if game.multiplayer:
            record["seat_outcomes"] = {
                s: game.outcome(result.final_info.get(s, {}), r) for s, r in result.returns.items()
            }
    finally:
        close_ledger(token)
    for seat, opponent in spec.opponents.items():
        record["opponent_agents"][seat] = opponent.describe(_model(policies.get(seat)))
    usage = _drain_usage(policies)
    if usage:
        record["usage"] = usage
    fallbacks = _opponent_fallbacks(usage, spec.opponents)
    if fallbacks is not None:
        record["opponent_fallbacks"] = fallbacks
    llm = ledger.as_dict(_backend_fallbacks(policies, usage))
    if llm:  # per backend: calls, requests, retries, faults, constraint verdicts, fallbacks
        record["llm"] = llm
    record["wall_seconds"] = round(time.perf_counter() - started, 6)
    if trajectories and result is not None:
        agents = {spec.seat: spec.agent, **{s: o.label for s, o in spec.opponents.items()}}
        meta = {k: record[k] for k in ("suite", "seat", "status", "return", "outcome")}
        # The state after each seat's last action (a step stores the state *before* its
        # action), so the skill bank also sees what the final action changed.
        meta["final_predicates"] = {
            seat: dict(info.get("predicates", {}))
            for seat, info in result.final_info.items()
            if isinstance(info, Mapping)
        }
        trajectory = Trajectory(spec.episode_id, spec.game, spec.seed, agents, result.steps, meta)
        path = write_mcap(trajectory_path(run_dir, spec.episode_id), trajectory)
        record["trajectory"] = str(path.relative_to(run_dir))
    write_json_atomic(record_path(run_dir, spec.episode_id), record)
    return record


def _existing_record(
    run_dir: Path,
    spec: EpisodeSpec,
    trajectories: bool,
    repair: bool,
    notify: Callable[[str], None],
) -> dict[str, Any] | None:
    """The episode's record if it can be trusted, else None (so the episode is rerun).

    A bad record (not UTF-8, truncated, missing a field) and the MCAP of an ``ok`` record that
    is missing or does not match it are reported one line each and, when ``repair``, moved
    into ``bad/`` so the rerun writes fresh files and the old ones stay for a look.
    """
    path = record_path(run_dir, spec.episode_id)
    try:
        record = read_record(path)
    except BadRecord as bad:
        if repair:
            notify(f"{bad}; moved to {move_aside(path)}, rerunning the episode")
        return None
    if record is None or not trajectories or record.get("status") != "ok":
        return record
    if record.get("fingerprint") != spec.fingerprint():
        return record  # stale: rerun anyway
    why = check_trajectory(run_dir, record)
    if why is None:
        return record
    if repair:
        mcap = trajectory_path(run_dir, spec.episode_id)
        where = f"; moved to {move_aside(mcap)}" if mcap.is_file() else ""
        notify(f"bad trajectory {mcap}: {why}{where}, rerunning the episode")
    return None


def _drain_usage(policies: Mapping[str, Any]) -> dict[str, Any]:
    """Each LLM seat's usage of the episode (calls, tokens, latency, counters), by seat."""
    usage = {}
    for seat, policy in policies.items():
        drain = getattr(policy, "drain_usage", None)
        if callable(drain):
            usage[seat] = drain()
    return usage


def _backend_fallbacks(policies: Mapping[str, Any], usage: Mapping[str, Any]) -> dict[str, int]:
    """Fallbacks of the episode summed per backend name (seats sharing a backend add up)."""
    out: dict[str, int] = {}
    for seat, policy in policies.items():
        name = _model(policy)
        counts = usage.get(seat, {}).get("counts") if isinstance(usage.get(seat), Mapping) else None
        if name is not None and isinstance(counts, Mapping):
            out[name] = out.get(name, 0) + int(counts.get("fallbacks", 0))
    return out


async def _preflight(suite: Suite, summary: RunSummary, notify: Callable[[str], None]) -> None:
    """Check each distinct agent and opponent of the run once, before its first episode.

    A server that is down or misconfigured raises here (one clear error), not in every
    episode. What a check found is one line through ``notify``.
    """
    entries = [(a.name, a.options) for a in suite.agents if a.label not in summary.skipped_agents]
    entries += [
        (g.opponents.name, g.opponents.options)
        for g in suite.games
        if g.game not in summary.skipped_games and game_spec(g.game).multiplayer
    ]
    seen: set[str] = set()
    for name, options in entries:
        key = json.dumps([name, options], sort_keys=True, default=str)
        if key not in seen:
            seen.add(key)
            line = await agent_preflight(name, options)
            if line:
                notify(f"preflight: {line}")


def _model(policy: Any) -> str | None:
    """What the policy's chat backend calls itself (``openai:MODEL``), if it has one."""
    name = getattr(getattr(policy, "backend", None), "name", None)
    return name if isinstance(name, str) and name else None


def _opponent_fallbacks(
    usage: Mapping[str, Any], opponents: Mapping[str, Any]
) -> dict[str, int] | None:
    """Fallbacks and decisions summed over the opponent seats that count them, or None.

    An LLM opponent whose replies never parse plays its deterministic fallback every turn;
    a win rate against it is a win rate against that fallback, and this says so.
    """
    counts = [
        usage[seat].get("counts") for seat in opponents if isinstance(usage.get(seat), Mapping)
    ]
    counts = [c for c in counts if isinstance(c, Mapping)]
    if not counts:
        return None
    return {
        "fallbacks": sum(int(c.get("fallbacks", 0)) for c in counts),
        "decisions": sum(int(c.get("decisions", 0)) for c in counts),
    }


def _announce_skips(skipped: dict[str, str], notify: Callable[[str], None]) -> None:
    for game, reason in skipped.items():
        notify(f"SKIPPED {game}: {reason}")


async def arun_suite(
    suite: Suite,
    run_dir: str | Path,
    *,
    retry_failed: bool = False,
    progress: Progress | None = None,
    notify: Callable[[str], None] | None = None,
) -> RunSummary:
    """Run every missing episode of ``suite`` into ``run_dir`` with bounded concurrency.

    Args:
        suite: the suite (already overridden by any command-line flags).
        run_dir: the run folder; created if needed.
        retry_failed: rerun episodes whose record says ``failed`` (default: keep them).
        progress: where to report finished episodes (default: nothing).
        notify: where loud messages go (skipped games); default stderr.
    """
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    progress = progress or NullProgress()
    notify = notify or (lambda message: print(message, file=sys.stderr))
    summary = RunSummary()
    for entry in suite.games:
        game = game_spec(entry.game)
        reason = availability(game)
        if reason is None and game.multiplayer:
            opponents = entry.opponents
            why = agent_availability(opponents.name, opponents.options)
            reason = None if why is None else f"opponent {opponents.label}: {why}"
        if reason is not None:
            summary.skipped_games[entry.game] = reason
    for agent in suite.agents:
        reason = agent_availability(agent.name, agent.options)
        if reason is not None:
            summary.skipped_agents[agent.label] = reason
    skipped = {**summary.skipped_games}
    skipped.update({f"agent {label}": why for label, why in summary.skipped_agents.items()})
    write_json_atomic(run_dir / "skipped.json", skipped)
    _announce_skips(skipped, notify)

    def runnable() -> Iterator[EpisodeSpec]:
        return (
            s
            for s in suite.episodes()
            if s.game not in summary.skipped_games and s.agent not in summary.skipped_agents
        )

    def pending(repair: bool) -> Iterator[EpisodeSpec]:
        """Episodes to run; ``repair`` (the first pass) moves bad files aside and says so."""
        for spec in runnable():
            existing = _existing_record(run_dir, spec, suite.trajectories, repair, notify)
            if existing is not None and existing.get("fingerprint") == spec.fingerprint():
                if not (retry_failed and existing.get("status") == "failed"):
                    continue
            elif existing is not None:
                summary.stale += 1
            yield spec

    summary.total = sum(1 for _ in runnable())
    todo = sum(1 for _ in pending(repair=True))
    summary.stale = 0  # counted again by the real pass below
    summary.resumed = summary.total - todo
    if todo:
        try:
            await _preflight(suite, summary, notify)
        except BaseException:
            await close_loop_resources()  # the preflight's HTTP clients die with the loop too
            raise
    queue = pending(repair=False)
    progress.start(summary.total, summary.resumed)

    async def worker() -> None:
        for spec in queue:  # a shared generator: each spec goes to exactly one worker
            record = await run_episode(spec, run_dir, suite.trajectories)
            summary.ran += 1
            summary.failed += record["status"] == "failed"
            progress.advance(record)

    try:
        await asyncio.gather(*(worker() for _ in range(min(suite.concurrency, max(todo, 1)))))
    finally:
        progress.close()
        await close_loop_resources()  # async HTTP clients of shared LLM backends die with the loop
    if summary.stale:
        notify(f"re-ran {summary.stale} episode(s) whose suite settings changed")
    return summary


def run_suite(suite: Suite, run_dir: str | Path, **kwargs: Any) -> RunSummary:
    """Blocking wrapper around :func:`arun_suite`."""
    return asyncio.run(arun_suite(suite, run_dir, **kwargs))
