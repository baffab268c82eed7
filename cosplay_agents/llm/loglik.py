"""Log-likelihood of several candidate replies after one prompt, for constrained choice.

The local backend picks among allowed strings by scoring each one as the whole reply (its
tokens plus the end-of-turn token) given the prompt. The prompt's key/value cache is computed
once; the question is how to run the candidates ("tails") over it:

* :func:`score_tree` (used whenever the cache can be cropped, as transformers' DynamicCache
  can): all tails go through **one** forward pass, laid end to end after the prompt, with a
  4-D attention mask in which every tail token sees the whole prompt and the earlier tokens of
  its own tail only, and with position ids that restart after the prompt for each tail. The
  cache is cropped back to the prompt afterwards. On a CPU the cost of a small model's forward
  pass is mostly reading its weights, so one pass over 34 Tetris placements instead of 34
  passes is several times faster, with no copy of the cache.
* :func:`score_batch` (caches that cannot be cropped): the tails as a right-padded batch over
  copies of the cache.

Both return exactly what scoring each ``prompt + tail`` from scratch returns, up to float
rounding (the tests check this against a plain forward pass).
"""

from __future__ import annotations

import copy
from typing import Any

__all__ = ["score_batch", "score_tree"]


def score_tree(
    model: Any,
    cache: Any,
    first: Any,
    tails: list[list[int]],
    prompt_len: int,
    cache_kw: str,
    *,
    max_tokens: int = 512,
) -> list[float]:
    """Sum log-probability of each tail after the cached prompt, in few forward passes.

    Args:
        model: the causal LM (a PEFT model passes the keywords through).
        cache: the prompt's croppable key/value cache; cropped back before returning.
        first: log-probabilities of the token after the prompt (predicts each tail's first).
        tails: token ids of each candidate reply.
        prompt_len: tokens in the prompt (the cache's length).
        cache_kw: the forward's name for the cache (``past_key_values`` or ``cache``).
        max_tokens: most tail tokens per pass (bounds the mask and logits memory).
    """
    import torch  # optional `local` extra (torch), loaded on use

    scores = [float(first[t[0]]) for t in tails]
    groups: list[list[int]] = [[]]
    width = 0
    for k, tail in enumerate(tails):
        size = len(tail) - 1
        if size == 0:
            continue
        if groups[-1] and width + size > max_tokens:
            groups.append([])
            width = 0
        groups[-1].append(k)
        width += size
    device = first.device
    for group in groups:
        if not group:
            continue
        inputs, positions, owner, targets = [], [], [], []
        for k in group:
            tail = tails[k]
            for j in range(len(tail) - 1):
                inputs.append(tail[j])
                positions.append(prompt_len + j)
                owner.append(k)
                targets.append(tail[j + 1])
        n = len(inputs)
        own = torch.tensor(owner)
        pos = torch.tensor(positions)
        sees = (own[:, None] == own[None, :]) & (pos[None, :] <= pos[:, None])
        dtype = model.dtype
        mask = torch.full((n, prompt_len + n), torch.finfo(dtype).min, dtype=dtype)
        mask[:, :prompt_len] = 0
        mask[:, prompt_len:].masked_fill_(sees, 0)
        try:
            out = model(
                input_ids=torch.tensor([inputs], device=device),
                position_ids=torch.tensor([positions], device=device),
                attention_mask=mask[None, None].to(device),
                use_cache=True,
                **{cache_kw: cache},
            )
        finally:
            extra = cache.get_seq_length() - prompt_len
            if extra > 0:  # a negative crop removes that many tokens, in every version
                cache.crop(-extra)
        logp = torch.log_softmax(out.logits[0].float(), dim=-1)
        picked = logp.gather(1, torch.tensor(targets, device=device)[:, None])[:, 0].tolist()
        for k, value in zip(owner, picked, strict=True):
            scores[k] += value
    return scores


def score_batch(
    model: Any,
    cache: Any,
    first: Any,
    tails: list[list[int]],
    prompt_len: int,
    cache_kw: str,
    pad_id: int,
    *,
    max_batch: int = 16,
) -> list[float]:
    """Sum log-probability of each tail: right-padded batches over copies of the cache."""
    import torch  # optional `local` extra (torch), loaded on use

    device = first.device
    scores: list[float] = []
    for start in range(0, len(tails), max_batch):
        chunk = tails[start : start + max_batch]
        width = max(len(t) for t in chunk)
        batch = torch.tensor([t + [pad_id] * (width - len(t)) for t in chunk], device=device)
        mask = torch.tensor([[1] * len(t) + [0] * (width - len(t)) for t in chunk])
        values = first[batch[:, 0]]
        if width > 1:
            past = copy.deepcopy(cache)
            past.batch_repeat_interleave(len(chunk))
            full_mask = torch.cat([torch.ones(len(chunk), prompt_len), mask], dim=1)
            out = model(
                input_ids=batch[:, :-1],
                attention_mask=full_mask[:, :-1].to(device),
                use_cache=True,
                **{cache_kw: past},
            )
            logp = torch.log_softmax(out.logits.float(), dim=-1)
            rest = logp.gather(2, batch[:, 1:, None])[..., 0] * mask[:, 1:].to(logp.device)
            values = values + rest.sum(dim=1)
        scores.extend(float(v) for v in values)
    return scores
