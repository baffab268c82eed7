"""Closing LLM clients with the event loop that owns them.

Async HTTP clients are bound to the event loop that made them, while backends are shared
across runs (one model or connection pool per process). Whoever owns a loop (the harness's
``arun_suite``, a training rollout, ``cosplay play``) closes the clients registered for it
before the loop ends, so no socket is left to the garbage collector, which would warn.
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable
from typing import TypeVar

__all__ = ["close_loop_resources", "on_loop_close", "run_owning_loop"]

_T = TypeVar("_T")

_LOOP_CLOSERS: dict[asyncio.AbstractEventLoop, list[Callable[[], Awaitable[None]]]] = {}


def on_loop_close(closer: Callable[[], Awaitable[None]]) -> None:
    """Register ``closer`` to run when the running loop's owner calls close_loop_resources.

    Async HTTP clients are bound to the event loop that made them, while backends are shared
    across runs (one model or connection pool per process); whoever owns the loop (the
    harness's ``arun_suite``) closes its clients before the loop ends, so no socket is left
    for the garbage collector.
    """
    _LOOP_CLOSERS.setdefault(asyncio.get_running_loop(), []).append(closer)


async def close_loop_resources() -> None:
    """Run and forget every closer registered for the running loop."""
    for closer in _LOOP_CLOSERS.pop(asyncio.get_running_loop(), []):
        await closer()


def run_owning_loop(coro: Awaitable[_T]) -> _T:
    """``asyncio.run(coro)``, as the loop's owner: its LLM clients are closed before it ends.

    Use it wherever a fresh loop plays episodes with backends that may speak HTTP (a bare
    ``asyncio.run`` would leave their sockets to the garbage collector, which warns).
    """

    async def owned() -> _T:
        try:
            return await coro
        finally:
            await close_loop_resources()

    return asyncio.run(owned())
