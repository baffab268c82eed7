"""The Ray actors that play episodes for :mod:`~cosplay_agents.harness.run.ray_executor`.

What runs inside a worker process: the start (the driver's agents installed, each game's
first env built) and the play of each episode through
:func:`~cosplay_agents.harness.run.episode_run.play_episode`. Two kinds, because how many
episodes a worker plays at once decides which costs less: an async actor for several at
once (LLM runs), a plain one for one at a time (CPU-bound games).
"""

from __future__ import annotations

import asyncio
import os
import sys
from collections.abc import Mapping
from types import ModuleType
from typing import TYPE_CHECKING

from cosplay_agents.core.loops import close_loop_resources
from cosplay_agents.decision.factory import close_shared_backends
from cosplay_agents.harness.agents import AgentFactory, install_factories
from cosplay_agents.harness.games import game_spec
from cosplay_agents.harness.run.episode import make_env
from cosplay_agents.harness.run.episode_run import EpisodeOutput, play_episode

if TYPE_CHECKING:
    from cosplay_agents.harness.suite.load import EpisodeSpec

__all__ = ["RAY_MISSING", "EpisodeWorker", "SerialEpisodeWorker", "import_ray"]

#: What a user without Ray is told to run.
RAY_MISSING = "the Ray executor needs Ray, an optional extra: pip install 'cosplay[ray]'"


def import_ray() -> ModuleType:
    """Import Ray, or raise an ImportError that says how to install it."""
    try:
        import ray  # the optional extra, imported only when the Ray executor is chosen
    except ImportError as exc:
        raise ImportError(RAY_MISSING) from exc
    return ray


class _WorkerBase:
    """What every worker does at start: install the driver's agents, warm up each game.

    Args:
        factories: the agent factories registered in the driver (see
            :func:`~cosplay_agents.harness.agents.registered_factories`), pickled there.
        import_path: the driver's ``sys.path``. Its folders that exist here are appended to
            this process's, before the factories are unpickled, so an agent defined in a
            module of the caller's own (a test, a benchmark) imports on a local cluster or one
            with a shared file system; elsewhere the worker fails to start, saying which
            module it could not import.
        games: ``(game, env_kwargs)`` of each game of the run; one env of each is built and
            closed here, so the imports and registrations a game's first env pays are part
            of the worker's start, not of an episode. An env that cannot be built is left to
            fail its episodes, each with a ``failed`` record, as it would locally.
    """

    def __init__(
        self, factories: bytes, import_path: list[str], games: list[tuple[str, dict]]
    ) -> None:
        known = set(sys.path)
        sys.path.extend(p for p in import_path if p not in known and os.path.isdir(p))
        loaded: Mapping[str, AgentFactory] = import_ray().cloudpickle.loads(factories)
        install_factories(loaded)
        for game, env_kwargs in games:
            try:
                make_env(game_spec(game), None, env_kwargs).close()
            except Exception:  # each episode of the game fails with it and records it
                continue

    def ready(self) -> int:
        """The worker's process id, once it has started (the driver waits for every one)."""
        return os.getpid()


class EpisodeWorker(_WorkerBase):
    """One Ray actor (async): plays the episodes it is sent, concurrently, on its event loop.

    The worker of a run with several episodes per worker in flight (an LLM run); see
    :class:`_WorkerBase` for its arguments.
    """

    async def play(self, spec: EpisodeSpec, trajectories: bool) -> EpisodeOutput:
        """Play one episode; the driver writes what comes back."""
        return await play_episode(spec, trajectories)

    async def close(self) -> None:
        """Close this loop's HTTP clients and the process's shared backends (end of a run)."""
        await close_loop_resources()
        close_shared_backends()


class SerialEpisodeWorker(_WorkerBase):
    """One Ray actor (plain, one task at a time): plays each episode on a loop of its own.

    The worker of a run with one episode per worker in flight (CPU-bound games). An async
    actor runs its coroutines on a second thread, and the hop to it and back cost 0.6 ms an
    episode here (2.6 ms against 3.2 ms around a 25 ms Diplomacy episode); this one runs the
    episode in the task's own thread. Its event loop is kept between episodes, so an LLM
    backend's clients live as long as the worker, as on :class:`EpisodeWorker`'s loop.
    """

    def __init__(
        self, factories: bytes, import_path: list[str], games: list[tuple[str, dict]]
    ) -> None:
        super().__init__(factories, import_path, games)
        self._loop = asyncio.new_event_loop()

    def play(self, spec: EpisodeSpec, trajectories: bool) -> EpisodeOutput:
        """Play one episode; the driver writes what comes back."""
        return self._loop.run_until_complete(play_episode(spec, trajectories))

    def close(self) -> None:
        """Close the loop's HTTP clients, the loop and the shared backends (end of a run)."""
        try:
            self._loop.run_until_complete(close_loop_resources())
        finally:
            self._loop.close()
            close_shared_backends()
