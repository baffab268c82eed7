"""The chat side of served rollouts: versioned adapter names, reply checks, the backend.

A pushed adapter is served under a name that carries its version (``action_taking-v3``,
:func:`served_name`); requests ask for the current one (:mod:`.server` pushes and
knows which that is). :class:`ReplyCheck` judges each reply by the ``model`` it names:

* the name asked for: accepted, and counted per served name (the run's records of who played);
* an **older version of the same adapter**: *refused*. It is counted (``stale``), asked again
  up to ``stale_retries`` times (a proxy or cache in front of the engine may lag), and then
  raised as :class:`StaleAdapterError`: playing on with an old policy would hand the trainer
  states its current policy did not visit;
* any other model: :class:`RolloutServerError` at once (the server serves something else).
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any, Protocol

from cosplay_agents.core.chat import BackendError, ChatResult, Message, UsageMeter
from cosplay_agents.llm.openai_backend import OpenAIBackend
from cosplay_agents.training.optim.adapters import AdapterModel
from cosplay_agents.training.rollout.chat import prompt_ids

__all__ = [
    "ReplyCheck",
    "RolloutServerError",
    "ServedChatBackend",
    "StaleAdapterError",
    "parse_served_name",
    "served_name",
]

_VERSIONED = re.compile(r"^(?P<adapter>.+)-v(?P<version>\d+)$")


class RolloutServerError(BackendError):
    """The rollout server cannot do what training needs (push, load, or serve an adapter)."""


class StaleAdapterError(RolloutServerError):
    """Replies kept coming from an older adapter version than the trainer's current one."""


def served_name(adapter: str, version: int) -> str:
    """The name a pushed adapter version is served under: ``action_taking-v3``."""
    return f"{adapter}-v{version}"


def parse_served_name(name: str) -> tuple[str, int] | None:
    """``(adapter, version)`` of a served name, or None if it carries no version."""
    match = _VERSIONED.match(name)
    return (match["adapter"], int(match["version"])) if match else None


class ReplyCheck:
    """Judges replies by the model they name, and counts them (see the module docstring).

    Attributes:
        calls: accepted replies per served name.
        stale: replies refused as coming from an older version.
    """

    def __init__(self, where: str, retries: int) -> None:
        if retries < 0:
            raise ValueError(f"stale_retries must be >= 0, got {retries}")
        self.where = where
        self.retries = retries
        self.calls: Counter[str] = Counter()
        self.stale = 0

    def accept(self, asked: str, result: ChatResult) -> bool:
        """True if ``result`` came from ``asked``; False (counted) if from an older version.

        Raises:
            RolloutServerError: the reply came from another model altogether.
        """
        got = result.model
        if got == asked:
            self.calls[asked] += 1
            return True
        mine, theirs = parse_served_name(asked), parse_served_name(got)
        if mine and theirs and mine[0] == theirs[0] and theirs[1] < mine[1]:
            self.stale += 1
            return False
        raise RolloutServerError(
            f"{self.where}: asked for {asked!r}, the reply came from {got!r}; the server must "
            "serve this run's adapters under the names it pushed"
        )

    def refused(self, asked: str, got: str) -> StaleAdapterError:
        """The error for a call whose every attempt came back stale."""
        attempts = self.retries + 1
        return StaleAdapterError(
            f"{self.where}: asked for {asked!r}; {attempts} repl{'y' if attempts == 1 else 'ies'} "
            f"in a row came from the older {got!r}: the server did not take the pushed adapter "
            "(stale replies are refused, never played)"
        )


class Server(Protocol):
    """What :class:`ServedChatBackend` needs of its server.

    That is :class:`~cosplay_agents.training.rollout.server.RolloutServer`, which imports this
    module (so the backend names it by this protocol, not by import).
    """

    model: AdapterModel
    replies: ReplyCheck

    @property
    def client(self) -> OpenAIBackend: ...

    def current(self, adapter: str | None) -> str: ...


class ServedChatBackend:
    """The decision agent's (and the bank's untrained replies') backend on the rollout server.

    Like :class:`~cosplay_agents.training.rollout.chat.TrainerChatBackend`, the per-call temperature
    and ``top_p`` are replaced by the trainer's (the states played must be the ones the
    trained policy visits), the reply budget is capped at the trainer's, and a prompt over
    ``max_prompt_tokens`` is refused (counted by the local tokenizer, the one the server's
    model shares). Results name the served adapter version in ``model``, so every decision
    record says which version played.
    """

    def __init__(
        self,
        server: Server,
        *,
        temperature: float,
        max_new_tokens: int,
        max_prompt_tokens: int = 1024,
        name: str = "rollout-server",
    ) -> None:
        self.server = server
        self.temperature = temperature
        self.max_new_tokens = max_new_tokens
        self.max_prompt_tokens = max_prompt_tokens
        self.name = name
        self.meter = UsageMeter()

    @property
    def adapters(self) -> list[str]:
        """The adapters this backend serves (by their unversioned names)."""
        return list(self.server.model.names)

    def count_tokens(self, messages: Sequence[Message]) -> int:
        """The prompt's exact token count (the agent fits its prompt to the budget with it)."""
        return len(prompt_ids(self.server.model.tokenizer, messages, 0))

    def _options(self, messages: Sequence[Message], options: Mapping[str, Any]) -> dict[str, Any]:
        prompt_ids(self.server.model.tokenizer, messages, self.max_prompt_tokens)  # refuse long
        out = {k: v for k, v in options.items() if k not in ("adapter", "temperature", "top_p")}
        out["max_tokens"] = min(int(options.get("max_tokens") or 256), self.max_new_tokens)
        return out | {"temperature": self.temperature, "top_p": 1.0}

    def _accepted(self, result: ChatResult, adapter: str | None) -> ChatResult:
        self.meter.record(result.usage, adapter)
        return replace(result, adapter=adapter)

    def chat(self, messages: Sequence[Message], **options: Any) -> ChatResult:
        """Ask the current version of ``adapter``; a stale reply is asked again, then raised."""
        adapter = options.get("adapter")
        asked = self.server.current(adapter)
        params = self._options(messages, options)
        check = self.server.replies
        for _ in range(check.retries + 1):
            result = self.server.client.chat(messages, adapter=asked, **params)
            if check.accept(asked, result):
                return self._accepted(result, adapter)
        raise check.refused(asked, result.model)

    async def achat(self, messages: Sequence[Message], **options: Any) -> ChatResult:
        """Awaitable :meth:`chat`."""
        adapter = options.get("adapter")
        asked = self.server.current(adapter)
        params = self._options(messages, options)
        check = self.server.replies
        for _ in range(check.retries + 1):
            result = await self.server.client.achat(messages, adapter=asked, **params)
            if check.accept(asked, result):
                return self._accepted(result, adapter)
        raise check.refused(asked, result.model)

    def close(self) -> None:
        """Nothing to release (the :class:`RolloutServer` owns the client)."""
