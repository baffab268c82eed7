"""Chat backends over the training model: the decision agent's sampler and the bank's sampler.

The real agents run unchanged during training; only their backend is the trainer's model:

* :class:`TrainerChatBackend` is an ordinary :class:`~cosplay_agents.core.chat.ChatBackend`
  for :class:`~cosplay_agents.decision.agent.SkillAgent`. Each reply is sampled token by token
  by :meth:`~cosplay_agents.training.optim.grpo.GRPOTrainer.sample` with the requested adapter, and
  the result carries ``training`` (prompt and completion token ids, the sampling policy's
  log-probabilities, adapter and adapter version). The agent copies it into the step's
  ``extras["calls"]``, so GRPO later trains on exactly the text the agent acted on.
* :class:`BankSampler` is the skill-bank agent's group sampler
  (:class:`~cosplay_agents.core.chat.GroupSampler`): each LLM hook of the pipeline gets
  ``G`` completions of its prompt with its own adapter (``segmentation``, ``contract``,
  ``curator``); the pipeline acts on the first and the sampler keeps the whole group with the
  stage's context for :mod:`cosplay_agents.training.credit.bank_rewards`. Its replies that are not
  trained on may be served by another backend (``served``: the rollout server, see
  :mod:`cosplay_agents.training.rollout.server`); the groups are always the trainer's own.

Per-call ``temperature`` is ignored on purpose: log-probabilities must come from the
distribution the trainer samples from (the GRPO config's temperature), or the PPO ratio would
compare unlike things. Evaluation builds the backend with ``greedy=True`` instead, so a
trained policy is measured as it plays (the agent's temperature 0), not as it explores.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from cosplay_agents.core.chat import (
    BackendError,
    ChatBackend,
    ChatResult,
    ModelNotFoundError,
    Usage,
    UsageMeter,
)
from cosplay_agents.core.records import SampledTokens
from cosplay_agents.training.optim.grpo import GRPOTrainer, Sample

__all__ = [
    "BankSampler",
    "PromptTooLong",
    "SampledGroup",
    "SampledResult",
    "TrainerChatBackend",
    "prompt_ids",
]


@dataclass(frozen=True)
class SampledResult(ChatResult):
    """A :class:`ChatResult` that also carries what training needs (``None`` for the base)."""

    training: SampledTokens | None = None


class PromptTooLong(BackendError):
    """A prompt over the backend's token budget: it is refused, never cut."""


def prompt_ids(tokenizer: Any, messages: Sequence[Mapping[str, str]], limit: int) -> list[int]:
    """Chat-template token ids of ``messages`` (generation prompt added).

    Raises:
        PromptTooLong: more than ``limit`` tokens (0: no limit). Cutting would drop the
            system rules or the question, so the caller fits the prompt instead (the decision
            agent's :class:`~cosplay_agents.decision.budget.PromptBudget`).
    """
    ids = tokenizer.apply_chat_template(
        [dict(m) for m in messages], add_generation_prompt=True, tokenize=True
    )
    if isinstance(ids, Mapping):
        ids = ids["input_ids"]
    ids = [int(i) for i in ids]
    if limit and len(ids) > limit:
        raise PromptTooLong(f"the prompt has {len(ids)} tokens, over the budget of {limit}")
    return ids


def _draw(
    trainer: GRPOTrainer,
    adapter: str | None,
    ids: list[int],
    n: int,
    seed: int | None,
    max_tokens: int | None,
    greedy: bool = False,
) -> list[Sample]:
    """Sample with ``adapter``, or with the base model (every adapter off) for ``None``."""
    model = trainer.model
    options = {"n": n, "seed": seed, "max_new_tokens": max_tokens, "greedy": greedy}
    if adapter is None:
        with model.reference():
            return trainer.sample(model.names[0], ids, **options)
    return trainer.sample(adapter, ids, **options)


class TrainerChatBackend:
    """The decision agent's backend during training and evaluation of trained adapters.

    Args:
        trainer: the trainer whose model samples (and whose versions stamp the samples).
        name: model name reported in results.
        max_prompt_tokens: the prompt budget; the decision agent fits its prompts to it, and
            a longer prompt is refused (:class:`PromptTooLong`), never cut.
        greedy: decode the most likely reply instead of sampling at the GRPO temperature:
            how a trained policy is *evaluated* (validation, evaluation, ablations, the
            learning benchmark), as the agent plays in ``cosplay bench`` (temperature 0).
            Its replies carry no ``training`` tokens: they are not the sampling policy's.
            Sampling (the default) is for rollouts that GRPO trains on.
    """

    def __init__(
        self,
        trainer: GRPOTrainer,
        name: str = "trainer",
        max_prompt_tokens: int = 1024,
        *,
        greedy: bool = False,
    ) -> None:
        self.trainer = trainer
        self.name = name
        self.greedy = greedy
        self.meter = UsageMeter()
        self.max_prompt_tokens = max_prompt_tokens

    @property
    def adapters(self) -> list[str]:
        """The adapters this backend serves (the agent's ``use_adapters="auto"`` reads it)."""
        return list(self.trainer.model.names)

    def count_tokens(self, messages: Sequence[Mapping[str, str]]) -> int:
        """The prompt's exact token count (the agent fits its prompt to the budget with it)."""
        return len(prompt_ids(self.trainer.model.tokenizer, messages, 0))

    def chat(
        self,
        messages: Sequence[Mapping[str, str]],
        *,
        adapter: str | None = None,
        n: int = 1,
        temperature: float = 0.0,
        top_p: float = 1.0,
        max_tokens: int = 256,
        seed: int | None = None,
        stop: Sequence[str] | None = None,
        choices: Sequence[str] | None = None,
    ) -> SampledResult:
        """Sample ``n`` replies; the first one's tokens go into ``training``."""
        if adapter is not None and adapter not in self.trainer.model.names:
            raise ModelNotFoundError(f"no adapter {adapter!r}; adapters: {self.adapters}")
        tok = self.trainer.model.tokenizer
        ids = prompt_ids(tok, messages, self.max_prompt_tokens)
        samples = _draw(self.trainer, adapter, ids, n, seed, max_tokens, self.greedy)
        texts = [tok.decode(s.completion_ids, skip_special_tokens=True) for s in samples]
        usage = Usage(len(ids) * n, sum(len(s.completion_ids) for s in samples))
        self.meter.record(usage, adapter)
        first = samples[0]
        training = None
        if adapter is not None and not self.greedy:
            training = SampledTokens(
                list(first.prompt_ids),
                list(first.completion_ids),
                [round(x, 7) for x in first.logprobs],
                adapter,
                first.version,
            )
        return SampledResult(
            texts, usage, self.name, adapter, finish_reasons=["sampled"] * n, training=training
        )

    async def achat(self, messages: Sequence[Mapping[str, str]], **options: Any) -> SampledResult:
        """Same as :meth:`chat` (sampling is CPU/GPU-bound; there is nothing to await)."""
        return self.chat(messages, **options)

    def close(self) -> None:
        """Nothing to release (the trainer owns the model)."""


@dataclass
class SampledGroup:
    """One skill-bank prompt and its ``G`` sampled completions, with the stage's context."""

    stage: str
    context: dict[str, Any]
    texts: list[str]
    samples: list[Sample]
    rewards: list[float] = field(default_factory=list)


class BankSampler:
    """Group sampler for the skill-bank agent's LLM hooks (see the module docstring).

    A :class:`~cosplay_agents.core.chat.GroupSampler`: replies are ordinary
    :class:`~cosplay_agents.core.chat.ChatResult` objects and usage goes to ``meter``.

    Args:
        trainer: the trainer whose model samples.
        group_size: completions per prompt (the G of GRPO).
        max_prompt_tokens: a stage prompt longer than this is not sampled (the stage keeps
            its deterministic answer, counted as a fallback); it is never cut.
        max_groups: at most this many prompts per stage are sampled in one bank update
            (see :meth:`sample_group` for what the others get), which bounds the cost.
        served: a chat backend for the replies that are not trained on (None: the trainer
            samples them too). Groups always come from the trainer, whose samples carry the
            log-probabilities GRPO needs.
    """

    name = "bank-sampler"

    def __init__(
        self,
        trainer: GRPOTrainer,
        group_size: int = 4,
        max_prompt_tokens: int = 1024,
        max_groups: int = 8,
        served: ChatBackend | None = None,
    ) -> None:
        self.trainer = trainer
        self.served = served
        self.group_size = group_size
        self.max_prompt_tokens = max_prompt_tokens
        self.max_groups = max_groups
        self.groups: list[SampledGroup] = []
        self.meter = UsageMeter()
        #: Stage prompts not sampled because they were over the budget.
        self.too_long = 0
        #: Protocol-writer replies sampled in this update (bounded like a stage's groups).
        self.untrained_replies = 0

    def _declined(self, adapter: str | None) -> ChatResult:
        """No texts: the stage keeps its deterministic answer and counts the fallback."""
        return ChatResult([], Usage(calls=0), self.name, adapter)

    def _ids(self, messages: Sequence[Mapping[str, str]]) -> list[int] | None:
        """The prompt's token ids, or None (counted) when it is over the budget."""
        try:
            return prompt_ids(self.trainer.model.tokenizer, messages, self.max_prompt_tokens)
        except PromptTooLong:
            self.too_long += 1
            return None

    def _reply(self, messages: Sequence[Mapping[str, str]], adapter: str) -> ChatResult:
        """One completion, not kept: for a stage with no reward to train on (protocol prose)."""
        tok = self.trainer.model.tokenizer
        ids = self._ids(messages)
        if ids is None:
            return self._declined(adapter)
        if self.served is not None:
            seed = int(self.trainer.rng.integers(0, 2**31 - 1))  # the run's stream, as sampling
            max_tokens = self.trainer.config.max_new_tokens
            result = self.served.chat(messages, adapter=adapter, seed=seed, max_tokens=max_tokens)
            self.meter.record(result.usage, adapter)
            return result
        (sample,) = self.trainer.sample(adapter, ids, n=1, group="untrained")
        usage = Usage(len(ids), len(sample.completion_ids))
        self.meter.record(usage, adapter)
        text = tok.decode(sample.completion_ids, skip_special_tokens=True)
        return ChatResult([text], usage, self.name, adapter, finish_reasons=["sampled"])

    def sample_group(
        self,
        messages: Sequence[Mapping[str, str]],
        *,
        adapter: str | None,
        choices: Sequence[str] | None,
        context: Mapping[str, Any],
    ) -> ChatResult:
        """Sample ``group_size`` completions with the stage's adapter; keep them; return them.

        The cost of a bank update is bounded per stage: past ``max_groups`` prompts of a
        stage the sampler declines (no texts), and the stage keeps its deterministic answer,
        counted as a fallback by the stage. Two exceptions, so the bound never decides for
        the model: the curator always gets one completion (not kept) past the bound, since a
        declined curator reply counts as a veto and its prompts are few (one per proposed
        mutation); and a call without a ``stage`` in its context (the protocol writer, whose
        prose has no Appendix D reward) gets one completion, not kept, up to ``max_groups``
        per update. A prompt over the budget gets no texts.
        """
        if adapter is None:
            return self._declined(adapter)
        if "stage" not in context:
            if self.untrained_replies >= self.max_groups:
                return self._declined(adapter)
            self.untrained_replies += 1
            return self._reply(messages, adapter)
        stage = str(context["stage"])
        if sum(g.stage == stage for g in self.groups) >= self.max_groups:
            return self._reply(messages, adapter) if stage == "curator" else self._declined(adapter)
        tok = self.trainer.model.tokenizer
        ids = self._ids(messages)
        if ids is None:
            return self._declined(adapter)
        samples = self.trainer.sample(
            adapter, ids, n=self.group_size, group=f"{stage}-{len(self.groups)}"
        )
        texts = [tok.decode(s.completion_ids, skip_special_tokens=True) for s in samples]
        self.groups.append(SampledGroup(stage, dict(context), texts, samples))
        usage = Usage(len(ids) * len(samples), sum(len(s.completion_ids) for s in samples))
        self.meter.record(usage, adapter)
        return ChatResult(texts, usage, self.name, adapter, finish_reasons=["sampled"] * len(texts))
