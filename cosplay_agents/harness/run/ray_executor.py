"""Episodes as Ray tasks: the same records, resume and failures as the local executor, on a cluster.

``cosplay bench --executor ray [--ray-address auto|ADDRESS] [--ray-workers N]``, or
``run_suite(suite, run_dir, executor=RayExecutor(address="auto", workers=8))``.

How it runs: ``workers`` Ray actors (one CPU each by default, spread over the cluster's
nodes) each own an event loop that plays the episodes sent to it (several at once when the
run's concurrency exceeds the workers, one at a time otherwise), through
:func:`~cosplay_agents.harness.run.episode_run.play_episode` (the local executor's play and
encoding in one call). The driver (the process that called ``run_suite``) decides what
runs, as the local executor does (resume, repair, preflight), keeps at most
``suite.concurrency`` episodes playing (a worker that plays one at a time has the next one
queued behind it, so Ray's dispatch overlaps play), sends each to the least busy worker,
and writes every returned record and MCAP trajectory into the run folder, atomically, as it
arrives. The run folder therefore need not be shared with the workers, and the records are
the local executor's, bit for bit except the timing fields
(:data:`~cosplay_agents.harness.run.episode_run.TIMING_FIELDS`).

Failures: a policy or env that raises makes a ``failed`` record in the worker, exactly as
locally. A worker that dies (killed, out of memory, a crashing extension) fails only the
episodes it was playing, each recorded as ``failed`` with the Ray error (one queued behind
them is sent again), and is replaced; the run goes on, and ``--retry-failed`` reruns the
failed ones. Every record written before stays.

Agents registered at run time with :func:`~cosplay_agents.harness.agents.register_agent`
travel to the workers with the run (Ray's cloudpickle); ``module:Class`` agents and every
built-in agent are imported there, so each node needs the same ``cosplay`` installed (a
``runtime_env`` in ``init_options`` can provide it). An LLM backend lives once per worker
process, so a server's per-process state (which constraint modes it honours, learned from
its first replies) is learned once per worker rather than once per run.

Ray is an optional extra, imported only when this executor is built:
``pip install 'cosplay[ray]'``.
"""

from __future__ import annotations

import asyncio
import itertools
import math
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

from cosplay_agents.harness.agents import registered_factories
from cosplay_agents.harness.games import availability, game_spec
from cosplay_agents.harness.run.episode_run import EpisodeOutput, failed_record, write_episode
from cosplay_agents.harness.run.ray_workers import (
    RAY_MISSING,
    EpisodeWorker,
    SerialEpisodeWorker,
    import_ray,
)

if TYPE_CHECKING:
    from cosplay_agents.harness.suite.load import EpisodeSpec, Suite

__all__ = [
    "RAY_MISSING",
    "EpisodeWorker",
    "SerialEpisodeWorker",
    "RayExecutor",
    "RayExecutorError",
    "import_ray",
]

#: Seconds a worker gets to close its HTTP clients and servers at the end of a run.
_CLOSE_TIMEOUT_S = 30.0


class RayExecutorError(RuntimeError):
    """The Ray cluster cannot run this suite (unreachable, or too small for the workers asked)."""


class RayExecutor:
    """Run episodes as Ray actor tasks (see the module docstring).

    Args:
        address: the cluster: ``"auto"`` (the one ``ray start`` began on this machine),
            ``"HOST:PORT"`` or ``"ray://HOST:10001"``; ``None`` connects to ``RAY_ADDRESS``
            if set, else starts a local Ray for the run and stops it afterwards. A Ray
            already initialised in this process (``ray.init`` in your code) is used as is.
        workers: how many worker actors (default: one per CPU of the cluster). A run with
            fewer episodes in flight than workers starts one worker per episode in flight.
        cpus_per_worker: CPUs Ray reserves for each worker (below 1 to place more workers
            than CPUs, for I/O-bound LLM runs).
        init_options: more keywords for ``ray.init`` (``runtime_env``, ``namespace``...).

    Raises:
        ImportError: Ray is not installed (the message says what to install).
        ValueError: ``workers`` or ``cpus_per_worker`` is not positive.
    """

    def __init__(
        self,
        address: str | None = None,
        workers: int | None = None,
        *,
        cpus_per_worker: float = 1.0,
        init_options: Mapping[str, Any] | None = None,
    ) -> None:
        if workers is not None and (isinstance(workers, bool) or workers < 1):
            raise ValueError(f"workers must be a positive integer, got {workers!r}")
        if not cpus_per_worker > 0:
            raise ValueError(f"cpus_per_worker must be > 0, got {cpus_per_worker!r}")
        self._ray = import_ray()
        self.address = address
        self.workers = workers
        self.cpus_per_worker = float(cpus_per_worker)
        self.init_options = dict(init_options or {})
        #: Seconds the last run spent starting its workers (``workers_start_s``) and then
        #: playing its episodes (``episodes_s``): a cluster's start-up is paid per run, not
        #: per episode, and a benchmark wants the two apart. Never written to a record.
        self.last_timings: dict[str, float] = {}
        #: How the last run laid out its workers: how many, and whether each played one
        #: episode at a time (plain actors with the next episode queued) or several at once.
        self.last_layout: dict[str, int | bool] = {}

    def __repr__(self) -> str:
        return f"RayExecutor(address={self.address!r}, workers={self.workers!r})"

    async def arun(
        self,
        specs: Iterator[EpisodeSpec],
        todo: int,
        run_dir: Path,
        suite: Suite,
        finished: Callable[[dict[str, Any]], None],
    ) -> None:
        """Play ``specs`` on the cluster and write each result into ``run_dir`` as it arrives."""
        ray = self._ray
        started = self._connect()
        try:
            count = min(self._worker_count(), max(todo, 1))
            in_flight_max = max(1, min(suite.concurrency, todo))
            per_worker = math.ceil(in_flight_max / count)
            submitted_max = in_flight_max
            if per_worker == 1:
                # Serial workers, one per episode in flight, each with the next episode
                # already queued behind its current one: Ray's dispatch of an episode then
                # overlaps the play of the one before, and still one at a time plays there.
                count = in_flight_max
                submitted_max = 2 * in_flight_max
            self.last_layout = {"workers": count, "serial": per_worker == 1}
            begun = time.perf_counter()
            pool = _Pool(ray, self._worker_options(per_worker), count,
                         registered_factories(_agent_names(suite)), _games(suite))  # fmt: skip
            try:
                await pool.started()
                started_at = time.perf_counter()
                await _dispatch(ray, pool, specs, submitted_max, run_dir, suite, finished,
                                serial=per_worker == 1)  # fmt: skip
                self.last_timings = {"workers_start_s": started_at - begun,
                                     "episodes_s": time.perf_counter() - started_at}  # fmt: skip
            except BaseException:  # interrupted: what the workers still hold is rerun later
                pool.kill()
                raise
            await pool.close()
        finally:
            if started:
                ray.shutdown()

    def _connect(self) -> bool:
        """Initialise Ray unless it is; True when this call started it (and must stop it)."""
        ray = self._ray
        if ray.is_initialized():
            return False
        options: dict[str, Any] = {"address": self.address, **self.init_options}
        if self.address is None:
            options.setdefault("include_dashboard", False)
        try:
            ray.init(**options)
        except (ConnectionError, ValueError, RuntimeError) as exc:
            where = self.address or "a new local cluster"
            raise RayExecutorError(f"cannot start or reach Ray at {where!r}: {exc}") from exc
        return True

    def _worker_count(self) -> int:
        """``workers``, checked against the cluster's CPUs (default: all of them)."""
        cpus = float(self._ray.cluster_resources().get("CPU", 0))
        fits = int(cpus // self.cpus_per_worker)
        if self.workers is None:
            return max(1, fits)
        if self.workers > fits:
            raise RayExecutorError(
                f"{self.workers} workers of {self.cpus_per_worker:g} CPU each need "
                f"{self.workers * self.cpus_per_worker:g} CPUs; the cluster has {cpus:g} "
                "(ask for fewer workers, or a smaller cpus_per_worker)"
            )
        return self.workers

    def _worker_options(self, concurrency: int) -> dict[str, Any]:
        return {
            "num_cpus": self.cpus_per_worker,
            "max_concurrency": concurrency,
            "scheduling_strategy": "SPREAD",
        }


class _Pool:
    """The worker actors of one run, by slot; a slot whose actor died gets a new one."""

    def __init__(
        self,
        ray: ModuleType,
        options: dict[str, Any],
        count: int,
        factories: dict[str, Any],
        games: list[tuple[str, dict]],
    ) -> None:
        serial = options.get("max_concurrency") == 1
        worker = SerialEpisodeWorker if serial else EpisodeWorker
        self._cls = ray.remote(worker).options(**options)
        self._args = (ray.cloudpickle.dumps(factories), list(sys.path), games)
        self._ray = ray
        self.actors = [self._cls.remote(*self._args) for _ in range(count)]
        self.load = [0] * count

    async def started(self) -> None:
        """Wait until every worker is up; one that cannot start stops the run, saying why.

        A worker that cannot start (an agent's module missing on its node) would fail every
        episode sent to it, so it is one error before any episode instead.
        """
        try:
            await asyncio.gather(*(asyncio.wrap_future(a.ready.remote().future())
                                   for a in self.actors))  # fmt: skip
        except self._ray.exceptions.RayError as exc:
            self.kill()
            raise RayExecutorError(f"a Ray worker could not start: {_first_line(exc)}") from exc

    def least_busy(self) -> int:
        return min(range(len(self.actors)), key=self.load.__getitem__)

    def replace(self, slot: int, dead: Any) -> None:
        """Start a new actor in ``slot`` if ``dead`` is still the one there."""
        if self.actors[slot] is dead:
            self._ray.kill(dead, no_restart=True)
            self.actors[slot] = self._cls.remote(*self._args)

    async def close(self) -> None:
        """Let each actor close its clients (bounded wait), then end it."""
        closing = [asyncio.wrap_future(a.close.remote().future()) for a in self.actors]
        await asyncio.wait(closing, timeout=_CLOSE_TIMEOUT_S)
        for future in closing:
            if future.done() and not future.cancelled():
                future.exception()  # a worker that died meanwhile: nothing left to close
        self.kill()

    def kill(self) -> None:
        """End every actor now (their processes, sockets and servers go with them)."""
        for actor in self.actors:
            self._ray.kill(actor, no_restart=True)


@dataclass(frozen=True)
class _Submitted:
    """An episode sent to a worker: which one, where, and in what order."""

    spec: EpisodeSpec
    slot: int
    actor: Any
    seq: int


async def _dispatch(
    ray: ModuleType,
    pool: _Pool,
    specs: Iterator[EpisodeSpec],
    limit: int,
    run_dir: Path,
    suite: Suite,
    finished: Callable[[dict[str, Any]], None],
    *,
    serial: bool = False,
) -> None:
    """Keep ``limit`` episodes submitted; write each result as it arrives.

    Submitted means playing or queued at a worker. A worker that dies fails the episodes it
    was playing. A ``serial`` worker plays its episodes in the order they were sent, so of
    those it held, only the oldest still outstanding was playing: that one gets the
    ``failed`` record, and the ones queued behind it, which never started, are sent again.
    (Should an earlier episode's result still be on its way, the one that crashed is sent
    again too, and fails on its second worker.)
    """
    in_flight: dict[asyncio.Future[Any], _Submitted] = {}
    again: list[EpisodeSpec] = []  # queued on a serial worker that died before playing them
    blamed: list[Any] = []  # dead serial workers whose playing episode has been recorded
    order = itertools.count()
    pending = iter(specs)
    more = True
    while True:
        while len(in_flight) < limit and (again or more):
            spec = again.pop(0) if again else next(pending, None)
            if spec is None:
                more = False
                break
            slot = pool.least_busy()
            actor = pool.actors[slot]
            ref = actor.play.remote(spec, suite.trajectories)
            in_flight[asyncio.wrap_future(ref.future())] = _Submitted(
                spec, slot, actor, next(order)
            )
            pool.load[slot] += 1
        if not in_flight:
            return
        done, _ = await asyncio.wait(in_flight, return_when=asyncio.FIRST_COMPLETED)
        for future in sorted(done, key=lambda f: in_flight[f].seq):
            task = in_flight.pop(future)
            pool.load[task.slot] -= 1
            try:
                output = future.result()
            except ray.exceptions.RayActorError as exc:  # the worker died with it in flight
                pool.replace(task.slot, task.actor)
                if serial and _was_queued(task, in_flight.values(), blamed):
                    again.append(task.spec)
                    continue
                output = EpisodeOutput(failed_record(task.spec, exc))
            except ray.exceptions.RayError as exc:  # raised outside the policy and env
                cause = getattr(exc, "cause", None)
                output = EpisodeOutput(failed_record(task.spec, cause or exc))
            finished(write_episode(run_dir, output))


def _was_queued(task: _Submitted, outstanding: Iterable[_Submitted], blamed: list[Any]) -> bool:
    """Whether ``task``, lost with its dead serial worker, was waiting rather than playing.

    The worker's playing episode is the oldest one it still held; once that one is known
    (``blamed`` holds the worker), every other one it held was waiting.
    """
    if any(dead is task.actor for dead in blamed):
        return True
    if any(o.actor is task.actor and o.seq < task.seq for o in outstanding):
        return True
    blamed.append(task.actor)
    return False


def _first_line(exc: BaseException) -> str:
    """The line of a Ray error that says what went wrong (its cause's, when it has one)."""
    cause = getattr(exc, "cause", None) or exc
    lines = [line.strip() for line in str(cause).splitlines() if line.strip()]
    named = [line for line in lines if "Error" in line.split(":")[0]]
    return (named or lines or [type(exc).__name__])[-1]


def _agent_names(suite: Suite) -> list[str]:
    """Every agent name the suite's episodes build (agents under test and opponents)."""
    names = [a.name for a in suite.agents]
    names += [g.opponents.name for g in suite.games]
    return names


def _games(suite: Suite) -> list[tuple[str, dict]]:
    """The suite's games that can run here (the others are skipped before any episode)."""
    return [(g.game, dict(g.env_kwargs)) for g in suite.games
            if availability(game_spec(g.game)) is None]  # fmt: skip
