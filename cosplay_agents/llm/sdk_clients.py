"""The OpenAI SDK's clients as the OpenAI-compatible backend holds them.

Kept apart from :mod:`cosplay_agents.llm.openai_backend` because it is about the SDK's own
objects (its clients and header sentinels, its stream chunks), not about calls, retries or
accounting.
"""

from __future__ import annotations

import asyncio
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import openai

__all__ = ["REQUESTS_PER_CLIENT", "LoopClients", "deltas", "request_headers"]

#: Requests in flight per async SDK client: each client's httpx pool scans all of its
#: connections for every request, which at 128 in flight on one client took 15% of the
#: driver's CPU; so a backend opens one client per this many of its ``max_concurrency``.
REQUESTS_PER_CLIENT = 32


@dataclass
class LoopClients:
    """One event loop's async SDK clients, handed out in turn, and its concurrency bound."""

    clients: list[openai.AsyncOpenAI]
    semaphore: asyncio.Semaphore
    turn: int = 0

    def next_client(self) -> openai.AsyncOpenAI:
        """The client whose turn it is (round robin spreads requests evenly over them)."""
        client = self.clients[self.turn % len(self.clients)]
        self.turn += 1
        return client


def request_headers(api_key: str | None, headers: Mapping[str, str]) -> dict[str, Any]:
    """Per-request headers: our key or none, and no organisation or project from the env."""
    out: dict[str, Any] = {"OpenAI-Organization": openai.Omit(), "OpenAI-Project": openai.Omit()}
    if not any(k.lower() == "authorization" for k in headers):
        out["Authorization"] = f"Bearer {api_key}" if api_key else openai.Omit()
    return out


def deltas(chunk: Any) -> list[str]:
    """The text a stream chunk adds to sample 0."""
    first = [c for c in chunk.choices or [] if int(getattr(c, "index", 0) or 0) == 0]
    return [str(c.delta.content) for c in first if c.delta is not None and c.delta.content]
