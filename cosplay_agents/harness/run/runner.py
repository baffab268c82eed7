"""Run a suite: episodes in flight concurrently, each written to disk the moment it ends.

Resume is by file: an episode whose record exists with the same fingerprint is skipped, so
rerunning the same command finishes what is missing and never duplicates an episode. A record
with another fingerprint (the suite changed under the same episode id) is rerun and
overwritten. An episode whose policy or env raises gets a ``failed`` record with the error and
the run goes on.

What an episode's record holds, and how it is played and written, is
:mod:`cosplay_agents.harness.run.episode_run`; this module decides which episodes run and hands
them to an executor: the local one (asyncio tasks in this process, the default) or
:class:`~cosplay_agents.harness.run.ray_executor.RayExecutor` (Ray actors on a cluster), which
make the same records. An agent that cannot run here (a local model without its extra) is
skipped like a game without its extra: loudly, in ``skipped.json`` as ``agent <label>``; a
game whose opponent cannot run here is skipped with that reason.

Before the first episode, each agent and opponent whose registration has a preflight (the
decision agent on an ``openai:MODEL`` server) is checked once: a server that is down or
serves another model is one error, not a run of failed episodes.

Memory stays flat in the number of episodes: specs are generated lazily, results go straight
to disk, and only per-(agent, game) running sums are kept.
"""

from __future__ import annotations

import asyncio
import json
import os
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from cosplay_agents.core.loops import close_loop_resources
from cosplay_agents.harness.agents import agent_availability, agent_preflight
from cosplay_agents.harness.games import availability, game_spec
from cosplay_agents.harness.run.episode_run import PlayedEpisode, play, run_episode, write_episode
from cosplay_agents.harness.run.progress import NullProgress, Progress
from cosplay_agents.harness.run.ray_executor import RayExecutor
from cosplay_agents.harness.run.records import (
    BadRecord,
    check_trajectory,
    move_aside,
    read_record,
    record_path,
    records_dir,
    trajectory_path,
    write_json_atomic,
)
from cosplay_agents.harness.suite.load import EpisodeSpec, Suite

__all__ = [
    "EXECUTORS",
    "Executor",
    "LocalExecutor",
    "RunSummary",
    "arun_suite",
    "resolve_executor",
    "run_episode",
    "run_suite",
]

#: What the local executor's writer waits after each episode it writes: 0 is one pass of the
#: event loop, so replies that arrived meanwhile are handled before the next episode's write.
WRITER_PAUSE_S = 0.0

#: The executors a name selects (``cosplay bench --executor NAME``, ``run_suite(executor=)``).
EXECUTORS = ("local", "ray")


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


class Executor(Protocol):
    """Runs episodes: where and how many at once is its business; the records are not.

    ``arun`` plays every spec of ``specs`` (``todo`` of them; a lazy iterator, so memory stays
    flat), writes each one's trajectory and record into ``run_dir`` as it ends, and calls
    ``finished(record)`` once per episode, in the driver's event loop.
    """

    async def arun(
        self,
        specs: Iterator[EpisodeSpec],
        todo: int,
        run_dir: Path,
        suite: Suite,
        finished: Callable[[dict[str, Any]], None],
    ) -> None:
        """Run ``specs`` into ``run_dir``; see the class docstring."""
        ...


@dataclass(frozen=True)
class LocalExecutor:
    """The default: episodes as asyncio tasks in this process, ``suite.concurrency`` at once.

    LLM calls overlap while one core plays the envs, which is what a run against a model
    server needs; CPU-bound games gain from more cores only with :class:`RayExecutor`.

    A slot that finishes an episode starts its next one at once and hands the finished one to
    a writer task, which encodes and writes one episode per pass of the event loop. Slots
    that wait on a model tend to finish together (they started together and the server
    answers them alike); encoding and writing each one inline made every slot's next request
    wait for all of that work in one burst, while with the writer it fills the loop's idle
    time between replies. At most ``concurrency`` played episodes wait for the writer (memory
    stays flat), and on cancellation (Ctrl-C) those are written before the error propagates,
    so nothing played is lost.
    """

    async def arun(
        self,
        specs: Iterator[EpisodeSpec],
        todo: int,
        run_dir: Path,
        suite: Suite,
        finished: Callable[[dict[str, Any]], None],
    ) -> None:
        """Run ``specs`` with ``suite.concurrency`` in flight (see :class:`Executor`)."""
        slots = min(suite.concurrency, max(todo, 1))
        played: asyncio.Queue[PlayedEpisode | None] = asyncio.Queue(maxsize=slots)

        def write(episode: PlayedEpisode) -> None:
            finished(write_episode(run_dir, episode.output()))

        async def worker() -> None:
            for spec in specs:  # a shared generator: each spec goes to exactly one worker
                episode = await play(spec, suite.trajectories)
                try:
                    await played.put(episode)
                except asyncio.CancelledError:  # waiting for room in the queue: write it now
                    write(episode)
                    raise

        async def writer() -> None:
            while (episode := await played.get()) is not None:
                write(episode)
                await asyncio.sleep(WRITER_PAUSE_S)  # one episode a pass: replies go first

        async def run_all() -> None:
            async with asyncio.TaskGroup() as group:
                group.create_task(writer())
                await asyncio.gather(*(group.create_task(worker()) for _ in range(slots)))
                await played.put(None)

        try:
            await run_all()
        except asyncio.CancelledError:
            while not played.empty():
                if (episode := played.get_nowait()) is not None:
                    write(episode)
            raise
        except BaseExceptionGroup as errors:  # the writer failed (a full disk): say what
            raise errors.exceptions[0] from None


def resolve_executor(executor: str | Executor) -> Executor:
    """The executor ``executor`` names (``"local"``, ``"ray"``), or ``executor`` itself.

    ``"ray"`` is a :class:`RayExecutor` with its defaults (the cluster in ``RAY_ADDRESS`` or a
    new local one, one worker per CPU); build one yourself for another address or size.

    Raises:
        ValueError: an unknown name (the message lists the accepted ones).
        ImportError: ``"ray"`` without Ray installed (the message says what to install).
    """
    if executor == "local":
        return LocalExecutor()
    if executor == "ray":
        return RayExecutor()
    if isinstance(executor, str) or not callable(getattr(executor, "arun", None)):
        raise ValueError(
            f"executor must be one of {', '.join(EXECUTORS)} or an object with an arun() "
            f"method (such as RayExecutor(address=...)), got {executor!r}"
        )
    return executor


def _existing_record(
    run_dir: Path,
    spec: EpisodeSpec,
    trajectories: bool,
    repair: bool,
    notify: Callable[[str], None],
    present: frozenset[str],
) -> dict[str, Any] | None:
    """The episode's record if it can be trusted, else None (so the episode is rerun).

    ``present`` names the record files the run folder held when the run started: an episode
    without one is new and costs no file system call (a fresh run of thousands checks each
    spec twice).

    A bad record (not UTF-8, truncated, missing a field) and the MCAP of an ``ok`` record that
    is missing or does not match it are reported one line each and, when ``repair``, moved
    into ``bad/`` so the rerun writes fresh files and the old ones stay for a look.
    """
    path = record_path(run_dir, spec.episode_id)
    if path.name not in present:
        return None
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
    executor: str | Executor = "local",
) -> RunSummary:
    """Run every missing episode of ``suite`` into ``run_dir`` with bounded concurrency.

    Args:
        suite: the suite (already overridden by any command-line flags).
        run_dir: the run folder; created if needed.
        retry_failed: rerun episodes whose record says ``failed`` (default: keep them).
        progress: where to report finished episodes (default: nothing).
        notify: where loud messages go (skipped games); default stderr.
        executor: where episodes run: ``"local"`` (asyncio tasks in this process, the
            default), ``"ray"`` (Ray actors; see :class:`RayExecutor`, which also takes an
            address and a worker count), or any :class:`Executor`. Every executor makes the
            same records, resumes and records failures the same way.

    Raises:
        ValueError: an unknown executor.
        ImportError: the Ray executor without Ray installed (``pip install 'cosplay[ray]'``).
    """
    runner = resolve_executor(executor)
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

    records = records_dir(run_dir)
    present = frozenset(os.listdir(records) if records.is_dir() else ())

    def pending(repair: bool) -> Iterator[EpisodeSpec]:
        """Episodes to run; ``repair`` (the first pass) moves bad files aside and says so."""
        for spec in runnable():
            existing = _existing_record(run_dir, spec, suite.trajectories, repair, notify, present)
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

    def finished(record: dict[str, Any]) -> None:
        summary.ran += 1
        summary.failed += record["status"] == "failed"
        progress.advance(record)

    try:
        if todo:
            await runner.arun(queue, todo, run_dir, suite, finished)
    finally:
        progress.close()
        await close_loop_resources()  # async HTTP clients of shared LLM backends die with the loop
    if summary.stale:
        notify(f"re-ran {summary.stale} episode(s) whose suite settings changed")
    return summary


def run_suite(suite: Suite, run_dir: str | Path, **kwargs: Any) -> RunSummary:
    """Blocking wrapper around :func:`arun_suite`."""
    return asyncio.run(arun_suite(suite, run_dir, **kwargs))
