"""Serving a decision written once as a generator of chat requests, blocking or awaiting.

A decision yields each :class:`~cosplay_agents.decision.actions.ChatRequest` it needs and is
sent back the :class:`~cosplay_agents.core.chat.ChatResult`; :class:`ChatDriven` serves it
with ``backend.chat`` in :meth:`~ChatDriven.act` and with ``await backend.achat`` in
:meth:`~ChatDriven.aact` (a choice among lettered options with ``backend.choose_option``, in
a worker thread when awaited). Writing the decision once is what keeps the sync and async paths
from drifting apart: the harness's asyncio executor and a plain Gymnasium loop play the same
agent.
"""

from __future__ import annotations

import asyncio
import time
from abc import ABC, abstractmethod
from collections.abc import Generator, Mapping
from typing import Any

from cosplay_agents.core.chat import BackendError, ChatBackend, ChatResult, Usage, UsageMeter
from cosplay_agents.decision.actions import ChatRequest
from cosplay_agents.llm.options import OPTION_LABELS

__all__ = ["ChatDriven", "Decision"]

#: A decision: yields chat requests, is sent their results, returns the action.
Decision = Generator[ChatRequest, ChatResult, Any]


class ChatDriven(ABC):
    """A policy whose decisions are :data:`Decision` generators, served over ``backend``.

    Subclasses set ``backend`` and ``meter`` and define :meth:`_decide` (the decision) and
    :meth:`_call` (a request's keyword arguments for ``chat``/``achat``).
    """

    backend: ChatBackend
    meter: UsageMeter

    @abstractmethod
    def _decide(self, observation: Any, info: Mapping[str, Any]) -> Decision:
        """The decision for ``observation``: yields requests, returns the action."""

    @abstractmethod
    def _call(self, request: ChatRequest) -> dict[str, Any]:
        """The ``chat``/``achat`` keyword arguments of ``request``."""

    def act(self, observation: Any, info: Mapping[str, Any]) -> Any:
        """Choose an action (blocking backend calls)."""
        gen = self._decide(observation, info)
        try:
            request = next(gen)
            while True:
                request = gen.send(self._serve(request, self._answer(request)))
        except StopIteration as stop:
            return stop.value

    async def aact(self, observation: Any, info: Mapping[str, Any]) -> Any:
        """Choose an action, awaiting the backend so other episodes run meanwhile."""
        gen = self._decide(observation, info)
        try:
            request = next(gen)
            while True:
                if request.options:
                    result = await asyncio.to_thread(self._answer, request)
                else:
                    result = await self.backend.achat(**self._call(request))
                request = gen.send(self._serve(request, result))
        except StopIteration as stop:
            return stop.value

    def _answer(self, request: ChatRequest) -> ChatResult:
        """A blocking answer: a chat reply, or a choice among lettered options.

        An option choice comes back as a :class:`ChatResult` whose text and ``chosen`` are the
        option's letter and whose ``scores`` are the options' log-probabilities, so records
        and usage treat both kinds of call alike.
        """
        kwargs = self._call(request)
        if not request.options:
            return self.backend.chat(**kwargs)
        choose = getattr(self.backend, "choose_option", None)
        if choose is None:
            raise BackendError(
                f"backend {self.backend.name!r} has no choose_option: decide='option' needs "
                "a local model (llm='smollm2' or a local folder)"
            )
        started = time.perf_counter()
        picked = choose(
            kwargs["messages"],
            request.options,
            temperature=kwargs["temperature"],
            seed=kwargs["seed"],
            adapter=kwargs["adapter"],
            readout=request.readout,
        )
        label = OPTION_LABELS[picked.index]
        return ChatResult(
            texts=[label],
            usage=Usage(picked.prompt_tokens, 0, time.perf_counter() - started),
            model=self.backend.name,
            adapter=kwargs["adapter"],
            chosen=[label],
            finish_reasons=["option"],
            constraint="option",
            scores=list(picked.logprobs),
        )

    def _serve(self, request: ChatRequest, result: ChatResult) -> ChatResult:
        """Count the call's token usage under its adapter, then hand the result on."""
        self.meter.record(result.usage, request.adapter)
        return result
