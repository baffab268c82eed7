"""What a GRPO batch is and how it is scored: samples, advantages, padding, log-probabilities.

The pieces of :mod:`.grpo` that do not depend on the trainer's state, kept apart so the
trainer file stays readable and so the multi-process path (:mod:`.distributed`) scores
exactly the way the one-process path does:

* :class:`Sample` / :class:`StepStats`: one sampled completion, and what one update did.
* :func:`draw_completions`: token-by-token sampling that keeps each token's log-probability.
* :func:`group_advantages`: the within-group normalisation of GRPO.
* :func:`pad_batch` / :func:`length_pieces`: right-padded tensors and length-sorted minibatches.
* :func:`completion_logprobs`: log-probabilities at completion positions only (the memory
  bound of an update), and :func:`scorer_module`, the same computation as a
  ``torch.nn.Module`` so ``DistributedDataParallel`` can wrap it (DDP synchronises gradients
  only for computations that go through a wrapped module's ``forward``).

torch is imported inside the functions that need it (the ``local`` extra).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "Sample",
    "StalePolicyError",
    "StepStats",
    "cache_kwargs",
    "completion_logprobs",
    "draw_completions",
    "group_advantages",
    "length_pieces",
    "pad_batch",
    "scorer_module",
]


class StalePolicyError(RuntimeError):
    """Samples were drawn by an older version of the adapter than the one being updated."""


@dataclass
class Sample:
    """One sampled completion and what is needed to train on it.

    Attributes:
        prompt_ids: token ids of the prompt.
        completion_ids: the sampled token ids (end-of-sequence included when it was drawn).
        logprobs: per completion token, its log-probability under the sampling policy.
        group: the starting point this sample shares with the rest of its group.
        adapter: the adapter that sampled it.
        version: that adapter's update count when it sampled.
        reward: filled in by the caller before :meth:`GRPOTrainer.step`.
    """

    prompt_ids: list[int]
    completion_ids: list[int]
    logprobs: list[float]
    group: str
    adapter: str
    version: int
    reward: float = 0.0


@dataclass
class StepStats:
    """What one update did (all JSON-safe)."""

    adapter: str
    samples: int = 0
    groups: int = 0
    zero_spread_groups: int = 0
    stale_samples: int = 0
    tokens: int = 0
    reward_mean: float = 0.0
    loss: float = 0.0
    kl: float = 0.0
    clip_fraction: float = 0.0
    optimizer_steps: int = 0
    seconds: float = 0.0
    version: int = 0
    extra: dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return asdict(self)


def group_advantages(
    rewards: Sequence[float],
    groups: Sequence[str],
    *,
    std_floor: float = 1e-6,
    adv_clip: float | None = None,
) -> tuple[list[float | None], int]:
    """Within-group normalised advantages; ``None`` for samples of zero-spread groups.

    Returns:
        ``(advantages, zero_spread_groups)``. The standard deviation is the population one
        (``ddof=0``), so a group of two with different rewards gets exactly ``+1`` and ``-1``.
    """
    if len(rewards) != len(groups):
        raise ValueError("one group key per reward is needed")
    members: dict[str, list[int]] = {}
    for i, g in enumerate(groups):
        members.setdefault(g, []).append(i)
    out: list[float | None] = [None] * len(rewards)
    flat = 0
    for idx in members.values():
        r = np.asarray([rewards[i] for i in idx], dtype=np.float64)
        std = float(r.std())
        if len(idx) < 2 or std <= std_floor:
            flat += 1
            continue
        for i, a in zip(idx, (r - r.mean()) / std, strict=True):
            out[i] = float(np.clip(a, -adv_clip, adv_clip)) if adv_clip is not None else float(a)
    return out, flat


def cache_kwargs(out: Any) -> dict[str, Any]:
    """The KV cache of ``out`` as the forward keyword this transformers version expects.

    transformers 5.x renamed ``past_key_values`` to ``cache`` (the old name warns).
    """
    cache = getattr(out, "cache", None)
    if cache is not None:
        return {"cache": cache}
    return {"past_key_values": out.past_key_values}


def draw_completions(
    model: Any,
    prompt_ids: Sequence[int],
    n: int,
    limit: int,
    temperature: float,
    generator: Any,
) -> tuple[list[list[int]], list[list[float]]]:
    """``n`` completions of ``prompt_ids`` by ``model``'s active adapter, and their log-probs.

    Each token is drawn from the temperature-scaled distribution with ``generator`` (a CPU
    ``torch.Generator``) and stored with its log-probability under that distribution; a row
    stops at the tokenizer's end-of-sequence token (kept) or after ``limit`` tokens. A
    ``temperature`` of 0 decodes greedily (the most likely token, its log-probability at
    temperature 1; not a distribution to train on). Runs without dropout and without
    gradients; the model's train/eval mode is restored after.
    """
    import torch  # optional `local` extra (torch), loaded on use

    eos = model.tokenizer.eos_token_id
    was_training = model.peft.training
    model.peft.eval()
    ids = torch.tensor([list(prompt_ids)], dtype=torch.long, device=model.device)
    tokens: list[list[int]] = [[] for _ in range(n)]
    lps: list[list[float]] = [[] for _ in range(n)]
    done = [False] * n
    try:
        with torch.no_grad():
            # The prompt is run once, with the LM head on its last position only; its KV
            # cache is then copied to the n rows that sample (n x less prompt compute, no
            # [n, prompt, vocab] logits).
            decoder, head = model.split_lm()
            out = decoder(input_ids=ids, use_cache=True)
            logits = head(out.last_hidden_state[:, -1:]).expand(n, -1, -1)
            cache = cache_kwargs(out)
            next(iter(cache.values())).batch_repeat_interleave(n)
            for _ in range(max(1, limit)):
                if temperature > 0:
                    logp = torch.log_softmax(logits[:, -1].float() / temperature, dim=-1)
                    nxt = torch.multinomial(logp.exp().cpu(), 1, generator=generator)
                    nxt = nxt.to(ids.device)
                else:  # greedy
                    logp = torch.log_softmax(logits[:, -1].float(), dim=-1)
                    nxt = logp.argmax(dim=-1, keepdim=True)
                chosen = logp.gather(1, nxt).squeeze(1).tolist()
                for i, (tok, lp) in enumerate(zip(nxt.squeeze(1).tolist(), chosen, strict=True)):
                    if not done[i]:
                        tokens[i].append(tok)
                        lps[i].append(lp)
                        done[i] = tok == eos
                if all(done):
                    break
                out = model.peft(input_ids=nxt, use_cache=True, **cache)
                logits, cache = out.logits, cache_kwargs(out)
    finally:
        model.peft.train(was_training)
    return tokens, lps


def pad_batch(samples: Sequence[Sample], pad: int, device: Any) -> tuple[Any, Any, Any, Any]:
    """Right-padded ``input_ids``, attention mask, completion mask and old log-probs.

    The masks are ``[batch, width - 1]``: column ``t`` is the position whose hidden state
    predicts token ``t + 1``, so a completion of ``c`` tokens after a prompt of ``p`` marks
    columns ``p - 1 .. p + c - 2``. The width is this batch's own longest sequence, so a
    minibatch of short samples is not padded to the longest sample of the whole step.
    """
    import torch  # optional `local` extra (torch), loaded on use

    seqs = [s.prompt_ids + s.completion_ids for s in samples]
    width = max(len(s) for s in seqs)
    ids = torch.full((len(seqs), width), pad, dtype=torch.long)
    attn = torch.zeros((len(seqs), width), dtype=torch.long)
    cmask = torch.zeros((len(seqs), width - 1), dtype=torch.float32)
    old = torch.zeros((len(seqs), width - 1), dtype=torch.float32)
    for i, (s, seq) in enumerate(zip(samples, seqs, strict=True)):
        ids[i, : len(seq)] = torch.tensor(seq)
        attn[i, : len(seq)] = 1
        start = len(s.prompt_ids) - 1  # logits at t predict token t + 1
        cmask[i, start : start + len(s.completion_ids)] = 1.0
        old[i, start : start + len(s.completion_ids)] = torch.tensor(s.logprobs)
    return ids.to(device), attn.to(device), cmask.to(device), old.to(device)


def length_pieces(samples: Sequence[Sample], size: int | None) -> list[list[int]]:
    """Indices of ``samples`` cut into pieces of ``size`` (``None``: one piece), shortest first.

    Samples are ordered by length before they are cut so a piece is padded to little more
    than its own longest sample (the order of the pieces does not change the accumulated
    gradient, which is a sum).
    """
    size = size or max(len(samples), 1)
    order = sorted(
        range(len(samples)),
        key=lambda i: len(samples[i].prompt_ids) + len(samples[i].completion_ids),
    )
    return [order[lo : lo + size] for lo in range(0, len(order), size)]


def completion_logprobs(
    decoder: Any, head: Any, ids: Any, attn: Any, mask: Any, temperature: float
) -> Any:
    """Log-probability of each next token, at the positions ``mask`` marks only.

    Returns a ``[batch, width - 1]`` tensor aligned with :func:`pad_batch`'s masks (zero
    where ``mask`` is 0). The decoder runs over the whole sequence (the prompt conditions the
    reply and LoRA trains on it too); the LM head sees only the marked rows (``mask.sum()``
    of them, not ``batch x width``), and the temperature-scaled ``log_softmax`` over the
    vocabulary and the gather run there alone: per row this is exactly the full computation,
    without the ``[batch, width, vocab]`` tensor. Without ``mask`` every real next token is
    scored (a diagnostic). A mask with no marked position still runs the decoder and yields
    exact zeros with a graph through every LoRA weight (a zero-weight pass; see
    :mod:`.distributed`).
    """
    import torch  # optional `local` extra (torch), loaded on use

    where = (attn[:, 1:] if mask is None else mask).bool()
    hidden = decoder(input_ids=ids, attention_mask=attn, use_cache=False).last_hidden_state
    logits = head(hidden[:, :-1][where]).float() / temperature  # [tokens, vocab]
    targets = ids[:, 1:][where].unsqueeze(1)
    picked = torch.log_softmax(logits, dim=-1).gather(1, targets).squeeze(1)
    return torch.zeros(where.shape, dtype=picked.dtype, device=picked.device).masked_scatter(
        where, picked
    )


@functools.cache
def _scorer_type() -> type:
    """The ``torch.nn.Module`` class of :func:`scorer_module`, built once torch is loaded."""
    import torch  # optional `local` extra (torch), loaded on use

    class CompletionScorer(torch.nn.Module):
        """``forward(ids, attn, mask)`` = :func:`completion_logprobs` of the wrapped model.

        Its only submodule is the PEFT model, so its parameters are the model's: DDP built
        over it registers the parameters that require grad when it is built (one adapter's).
        """

        def __init__(self, adapters: Any, temperature: float) -> None:
            super().__init__()
            self.adapters = adapters  # the AdapterModel (not a module: split_lm checks it)
            self.peft = adapters.peft
            self.temperature = temperature

        def forward(self, ids: Any, attn: Any, mask: Any) -> Any:
            decoder, head = self.adapters.split_lm()
            return completion_logprobs(decoder, head, ids, attn, mask, self.temperature)

    return CompletionScorer


def scorer_module(adapters: Any, temperature: float) -> Any:
    """A module whose forward is :func:`completion_logprobs` over ``adapters`` (an AdapterModel)."""
    return _scorer_type()(adapters, temperature)
