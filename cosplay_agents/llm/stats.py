"""What an HTTP chat backend did, counted per call, per backend and per episode.

A record that says "36 calls" when 50 requests went out, or "json_schema" when the server
ignored the schema, misleads whoever reads it. So every chat call of
:class:`~cosplay_agents.llm.openai_backend.OpenAIBackend` fills one :class:`CallTally`
(requests sent, retries, faults by kind, whether the constraint was honoured, how ``n`` was
served, model mismatches), and the tally is added twice:

- to the backend's own :class:`BackendStats` (``backend.stats``), the run-wide totals;
- to the :class:`EpisodeLedger` of the episode the call was made for, if one is open.

Backends are shared by concurrent episodes, so a backend's totals cannot be split per
episode afterwards. The ledger is found through a :class:`contextvars.ContextVar` instead:
the harness opens one per episode (:func:`episode_ledger`), and asyncio tasks and
``asyncio.to_thread`` carry it to every call made while the episode plays, whichever seat
makes it. The ledger keys its counts by backend name, so a record says what each backend did.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from contextvars import ContextVar, Token
from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "BackendStats",
    "CallTally",
    "EpisodeLedger",
    "close_ledger",
    "current_ledger",
    "episode_ledger",
    "open_ledger",
]


@dataclass
class CallTally:
    """One chat call's transport facts (filled while the call runs, then added up).

    Attributes:
        calls: chat calls answered (1 for a call, the sum in totals).
        requests: HTTP requests sent: first attempts, retries, the requests that emulate
            ``n``, the plain request after a rejected constraint.
        retries: attempts repeated after a transient fault.
        faults: failed attempts by kind (``timeout``, ``connection``, ``http_429``,
            ``http_5xx``, ``structured_rejected``, ``model_not_found``, ...).
        constraint: per constraint mode, replies that conformed (``honoured``) and replies
            that did not (``not_honoured``: parsed as free text instead).
        parsed: calls whose choices were sent as a plain instruction and matched afterwards.
        n: calls with ``n > 1``, by how they were served (``native`` or ``emulated``).
        model_mismatches: replies that named another model than the one asked for.
    """

    calls: int = 0
    requests: int = 0
    retries: int = 0
    faults: dict[str, int] = field(default_factory=dict)
    constraint: dict[str, dict[str, int]] = field(default_factory=dict)
    parsed: int = 0
    n: dict[str, int] = field(default_factory=dict)
    model_mismatches: int = 0

    def fault(self, kind: str) -> None:
        """Count one failed attempt of ``kind``."""
        self.faults[kind] = self.faults.get(kind, 0) + 1

    def verdict(self, mode: str, honoured: bool) -> None:
        """Count one reply to a ``mode``-constrained request: conforming or not."""
        slot = self.constraint.setdefault(mode, {"honoured": 0, "not_honoured": 0})
        slot["honoured" if honoured else "not_honoured"] += 1

    def add(self, other: CallTally) -> None:
        """Add ``other`` into this tally."""
        self.calls += other.calls
        self.requests += other.requests
        self.retries += other.retries
        self.parsed += other.parsed
        self.model_mismatches += other.model_mismatches
        for kind, count in other.faults.items():
            self.faults[kind] = self.faults.get(kind, 0) + count
        for kind, count in other.n.items():
            self.n[kind] = self.n.get(kind, 0) + count
        for mode, slot in other.constraint.items():
            mine = self.constraint.setdefault(mode, {"honoured": 0, "not_honoured": 0})
            for key, count in slot.items():
                mine[key] = mine.get(key, 0) + count

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form, keys sorted, for records."""
        return {
            "calls": self.calls,
            "requests": self.requests,
            "retries": self.retries,
            "faults": dict(sorted(self.faults.items())),
            "constraint": {m: dict(s) for m, s in sorted(self.constraint.items())},
            "parsed": self.parsed,
            "n": dict(sorted(self.n.items())),
            "model_mismatches": self.model_mismatches,
        }


class BackendStats:
    """Thread-safe running totals of one backend's tallies (the whole run's, never reset)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._total = CallTally()

    def add(self, tally: CallTally) -> None:
        """Add one call's tally."""
        with self._lock:
            self._total.add(tally)

    def snapshot(self) -> dict[str, Any]:
        """The totals so far, JSON-ready."""
        with self._lock:
            return self._total.as_dict()


class EpisodeLedger:
    """Tallies of the calls made for one episode, by backend name (thread-safe)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._by_backend: dict[str, CallTally] = {}

    def add(self, backend: str, tally: CallTally) -> None:
        """Add one call's tally under ``backend``."""
        with self._lock:
            self._by_backend.setdefault(backend, CallTally()).add(tally)

    def as_dict(self, fallbacks: Mapping[str, int] | None = None) -> dict[str, dict[str, Any]]:
        """Per backend name, its counts, JSON-ready.

        ``fallbacks`` (decisions a rule replaced, per backend, counted by the agents) joins
        each entry, so one place says how the backend fared; a backend that made no call for
        the episode has no entry.
        """
        with self._lock:
            out = {name: tally.as_dict() for name, tally in sorted(self._by_backend.items())}
        for name, count in (fallbacks or {}).items():
            if name in out:
                out[name]["fallbacks"] = int(count)
        return out


_LEDGER: ContextVar[EpisodeLedger | None] = ContextVar("cosplay_llm_ledger", default=None)


def current_ledger() -> EpisodeLedger | None:
    """The ledger of the episode being played in this context, if any."""
    return _LEDGER.get()


def open_ledger() -> tuple[EpisodeLedger, Token[EpisodeLedger | None]]:
    """Open a ledger for this context; pass the token to :func:`close_ledger` at the end.

    For a caller whose episode is one ``try`` statement (the harness's runner): it opens the
    ledger before and closes it in the ``finally`` clause. Elsewhere, :func:`episode_ledger`.
    """
    ledger = EpisodeLedger()
    return ledger, _LEDGER.set(ledger)


def close_ledger(token: Token[EpisodeLedger | None]) -> None:
    """Stop counting into the ledger :func:`open_ledger` opened."""
    _LEDGER.reset(token)


@contextmanager
def episode_ledger() -> Iterator[EpisodeLedger]:
    """Open a ledger for the calls made in this context until the block ends."""
    ledger, token = open_ledger()
    try:
        yield ledger
    finally:
        close_ledger(token)
