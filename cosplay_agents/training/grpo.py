"""Hand-written, on-policy GRPO over one LoRA adapter at a time.

What "done right" means here (each point answers a flaw of the reference code):

* **On-policy, on the sampled text.** :meth:`GRPOTrainer.sample` draws completions token by
  token and stores, with each token, its log-probability under the sampling policy (the
  temperature-scaled distribution it was drawn from). The loss is computed on exactly those
  tokens, and the PPO ratio is ``exp(logp_now - logp_sampling)``, so the first epoch's ratio is
  the real one, not a recomputed 1.
* **Groups share a starting point.** Every :class:`Sample` carries a ``group`` key (a prompt,
  a state, or a rollout seed); advantages are ``(r - mean) / std`` within the group. A group
  whose rewards have no spread gives no signal: it is dropped and counted
  (``zero_spread_groups``), never padded with a tie-break.
* **KL against the base model.** The reference log-probabilities come from the same network
  with every adapter disabled; the penalty is the non-negative ``k3`` estimator
  ``exp(ref - lp) - (ref - lp) - 1`` per token. LoRA's zero-initialised B makes it exactly 0
  before the first update.
* **Only the active adapter changes.** Each adapter has its own AdamW over its own LoRA
  tensors; everything else has ``requires_grad`` off.
* **Memory bounded by the minibatch, not the batch.** Log-probabilities are taken at
  completion positions only: the decoder's hidden states are computed for the whole sequence
  (the prompt conditions the reply and LoRA trains on it too), but the LM head, the
  full-vocabulary ``log_softmax`` and the gather run on the states that predict completion
  tokens alone, so no ``[batch, sequence, vocab]`` tensor over prompt positions exists (for a
  470-token prompt and a 20-token reply that is ~24x fewer head rows, and the head rows are
  what scales with the 49,152-word vocabulary). Samples are processed ``minibatch`` at a time
  with gradient accumulation and one optimiser step per epoch; the loss is the token mean over
  the whole batch, so any minibatch size gives the same gradient as the whole batch at once.
* **No silent staleness.** The trainer counts updates per adapter (``version``); samples drawn
  under an older version are refused unless the caller passes ``allow_stale=True``, and then
  they are counted in ``stale_samples``.

Randomness: the trainer's own ``numpy`` generator seeds a ``torch.Generator`` for sampling and,
inside ``torch.random.fork_rng``, the dropout masks of each update; the
caller's global torch stream is never advanced, and :meth:`state_dict` restores all of it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from cosplay_agents.training.adapters import AdapterModel
from cosplay_agents.training.grpo_config import GRPOConfig

__all__ = ["GRPOTrainer", "Sample", "StalePolicyError", "StepStats", "group_advantages"]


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


def _cache_kwargs(out: Any) -> dict[str, Any]:
    """The KV cache of ``out`` as the forward keyword this transformers version expects.

    transformers 5.x renamed ``past_key_values`` to ``cache`` (the old name warns).
    """
    cache = getattr(out, "cache", None)
    if cache is not None:
        return {"cache": cache}
    return {"past_key_values": out.past_key_values}


class GRPOTrainer:
    """Samples groups of completions and applies clipped GRPO updates to one adapter at a time.

    Args:
        model: the base model with its adapters.
        config: GRPO settings (see :func:`~cosplay_agents.training.grpo_config.game_schedule`).
        seed: seed of the trainer's own random stream.
    """

    def __init__(
        self,
        model: AdapterModel,
        config: GRPOConfig = GRPOConfig(),  # noqa: B008 (frozen)
        seed: int = 0,
    ) -> None:
        import torch  # optional `local` extra (torch), loaded on use

        self.model = model
        self.config = config
        self.rng = np.random.default_rng(seed)
        self.versions: dict[str, int] = dict.fromkeys(model.names, 0)
        self.optimizers: dict[str, Any] = {}
        for name in model.names:
            params = list(model.parameters(name).values())
            self.optimizers[name] = torch.optim.AdamW(params, lr=config.lr, weight_decay=0.0)

    # ------------------------------------------------------------------ sampling

    def _seed(self) -> int:
        return int(self.rng.integers(0, 2**31 - 1))

    def sample(
        self,
        adapter: str,
        prompt_ids: Sequence[int],
        n: int | None = None,
        group: str = "",
        *,
        seed: int | None = None,
        max_new_tokens: int | None = None,
    ) -> list[Sample]:
        """Draw ``n`` (default ``group_size``) completions of one prompt with ``adapter``.

        ``seed`` fixes this call's sampling stream (a policy seed, so evaluation episodes are
        reproducible in any order); without it the draw comes from the trainer's own stream
        (checkpointed, so a resumed run draws the same). ``max_new_tokens`` lowers the
        configured length cap for this call.
        """
        import torch  # optional `local` extra (torch), loaded on use

        cfg = self.config
        n = cfg.group_size if n is None else n
        limit = (
            cfg.max_new_tokens
            if max_new_tokens is None
            else min(max_new_tokens, cfg.max_new_tokens)
        )
        model = self.model
        model.activate(adapter)
        gen = torch.Generator(device="cpu").manual_seed(self._seed() if seed is None else seed)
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
                cache = _cache_kwargs(out)
                next(iter(cache.values())).batch_repeat_interleave(n)
                for _ in range(max(1, limit)):
                    logp = torch.log_softmax(logits[:, -1].float() / cfg.temperature, dim=-1)
                    nxt = torch.multinomial(logp.exp().cpu(), 1, generator=gen).to(ids.device)
                    chosen = logp.gather(1, nxt).squeeze(1).tolist()
                    for i, (tok, lp) in enumerate(
                        zip(nxt.squeeze(1).tolist(), chosen, strict=True)
                    ):
                        if not done[i]:
                            tokens[i].append(tok)
                            lps[i].append(lp)
                            done[i] = tok == eos
                    if all(done):
                        break
                    out = model.peft(input_ids=nxt, use_cache=True, **cache)
                    logits, cache = out.logits, _cache_kwargs(out)
        finally:
            model.peft.train(was_training)
        version = self.versions[adapter]
        return [
            Sample(list(prompt_ids), tokens[i], lps[i], group or "g", adapter, version)
            for i in range(n)
        ]

    # ------------------------------------------------------------------ update

    def _batch(self, samples: Sequence[Sample]) -> tuple[Any, Any, Any, Any]:
        """Right-padded ``input_ids``, attention mask, completion mask and old log-probs.

        The masks are ``[batch, width - 1]``: column ``t`` is the position whose hidden state
        predicts token ``t + 1``, so a completion of ``c`` tokens after a prompt of ``p`` marks
        columns ``p - 1 .. p + c - 2``. The width is this batch's own longest sequence, so a
        minibatch of short samples is not padded to the longest sample of the whole step.
        """
        import torch  # optional `local` extra (torch), loaded on use

        pad = self.model.tokenizer.pad_token_id or 0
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
        dev = self.model.device
        return ids.to(dev), attn.to(dev), cmask.to(dev), old.to(dev)

    def _minibatches(self, samples: Sequence[Sample]) -> list[tuple[list[int], Any]]:
        """``(indices, _batch(...))`` per minibatch of ``samples``, similar lengths together.

        Samples are ordered by length before they are cut into ``minibatch``-sized pieces so a
        piece is padded to little more than its own longest sample (the order of the pieces
        does not change the accumulated gradient, which is a sum).
        """
        size = self.config.minibatch or max(len(samples), 1)
        order = sorted(
            range(len(samples)),
            key=lambda i: len(samples[i].prompt_ids) + len(samples[i].completion_ids),
        )
        pieces = [order[lo : lo + size] for lo in range(0, len(order), size)]
        return [(p, self._batch([samples[i] for i in p])) for p in pieces]

    def _logprobs(self, ids: Any, attn: Any, mask: Any = None) -> Any:
        """Log-probability of each next token, at the positions ``mask`` marks only.

        Returns a ``[batch, width - 1]`` tensor aligned with :meth:`_batch`'s masks (zero
        where ``mask`` is 0). The decoder runs over the whole sequence; the LM head sees only
        the marked rows (``mask.sum()`` of them, not ``batch x width``), and the
        temperature-scaled ``log_softmax`` over the vocabulary and the gather run there alone:
        per row this is exactly the full computation, without the ``[batch, width, vocab]``
        tensor. Without ``mask`` every real next token is scored (a diagnostic; training and
        :meth:`kl` always pass the completion mask).
        """
        import torch  # optional `local` extra (torch), loaded on use

        decoder, head = self.model.split_lm()
        where = (attn[:, 1:] if mask is None else mask).bool()
        hidden = decoder(input_ids=ids, attention_mask=attn, use_cache=False).last_hidden_state
        logits = head(hidden[:, :-1][where]).float() / self.config.temperature  # [tokens, vocab]
        targets = ids[:, 1:][where].unsqueeze(1)
        picked = torch.log_softmax(logits, dim=-1).gather(1, targets).squeeze(1)
        return torch.zeros(where.shape, dtype=picked.dtype, device=picked.device).masked_scatter(
            where, picked
        )

    def step(
        self,
        samples: Sequence[Sample],
        *,
        advantages: Sequence[float | None] | None = None,
        allow_stale: bool = False,
    ) -> StepStats:
        """One GRPO update of the adapter that drew ``samples`` (all from one adapter).

        ``advantages`` (one per sample, ``None`` = no signal) replaces the per-sample group
        normalisation when the group unit is not the sample: rollouts from one seed are
        compared as whole episodes, and every decision of an episode gets its episode's
        advantage (see :func:`group_advantages` for computing them).

        Each epoch is one optimiser step. Its loss is
        ``sum over completion tokens of (surrogate + kl_coef * k3) / completion tokens``
        over the whole batch; each minibatch contributes its own tokens' sum divided by that
        batch-wide count and is backpropagated at once, so the accumulated gradient is the
        whole-batch gradient whatever ``minibatch`` is, while only one minibatch's activations
        are alive at a time.

        Raises:
            ValueError: samples from several adapters, or a sample with no completion tokens.
            StalePolicyError: a sample predates the adapter's last update (unless allowed).
        """
        import torch  # optional `local` extra (torch), loaded on use

        started = time.perf_counter()
        adapters = {s.adapter for s in samples}
        if len(adapters) != 1:
            raise ValueError(f"one update trains one adapter; samples come from {sorted(adapters)}")
        adapter = adapters.pop()
        cfg, model = self.config, self.model
        version = self.versions[adapter]
        stale = sum(s.version != version for s in samples)
        if stale and not allow_stale:
            raise StalePolicyError(
                f"{stale} sample(s) were drawn by {adapter!r} before its update {version}; "
                "resample, or pass allow_stale=True to train off-policy knowingly"
            )
        if any(not s.completion_ids or len(s.completion_ids) != len(s.logprobs) for s in samples):
            raise ValueError("every sample needs completion tokens with one log-prob each")
        if advantages is None:
            adv, flat = group_advantages(
                [s.reward for s in samples],
                [s.group for s in samples],
                std_floor=cfg.std_floor,
                adv_clip=cfg.adv_clip,
            )
        else:
            if len(advantages) != len(samples):
                raise ValueError("one advantage per sample is needed")
            adv = list(advantages)
            flat = len({s.group for s, a in zip(samples, adv, strict=True) if a is None})
        stats = StepStats(
            adapter,
            samples=len(samples),
            groups=len({s.group for s in samples}),
            zero_spread_groups=flat,
            stale_samples=stale,
            reward_mean=float(np.mean([s.reward for s in samples])) if samples else 0.0,
        )
        keep = [i for i, a in enumerate(adv) if a is not None]
        if not keep:
            stats.seconds = time.perf_counter() - started
            stats.version = version
            return stats
        batch = [samples[i] for i in keep]
        kept_adv = [adv[i] for i in keep]
        pieces = []  # (ids, attn, cmask, old, advantages [m, 1], reference log-probs)
        model.activate(adapter)
        with torch.no_grad(), model.reference():
            for idx, (ids, attn, cmask, old) in self._minibatches(batch):
                a = torch.tensor([kept_adv[i] for i in idx], device=model.device).unsqueeze(1)
                pieces.append((ids, attn, cmask, old, a, self._logprobs(ids, attn, cmask)))
        tokens = sum(int(p[2].sum().item()) for p in pieces)
        stats.tokens = tokens
        denom = max(tokens, 1)
        opt = self.optimizers[adapter]
        kls, losses, clips = [], [], []
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self._seed())
            model.peft.train()
            for _ in range(cfg.epochs):
                opt.zero_grad(set_to_none=True)
                loss_sum = kl_sum = clip_sum = 0.0
                for ids, attn, mask, old, a, ref in pieces:
                    lp = self._logprobs(ids, attn, mask)
                    ratio = torch.exp(lp - old)
                    clipped = torch.clamp(ratio, 1 - cfg.clip, 1 + cfg.clip)
                    surrogate = -torch.minimum(ratio * a, clipped * a)
                    delta = ref - lp
                    kl = torch.exp(delta) - delta - 1
                    part = ((surrogate + cfg.kl_coef * kl) * mask).sum() / denom
                    part.backward()
                    loss_sum += float(part.item())
                    kl_sum += float((kl.detach() * mask).sum().item())
                    out_of_range = ((ratio.detach() - clipped.detach()).abs() > 1e-8).float()
                    clip_sum += float((out_of_range * mask).sum().item())
                torch.nn.utils.clip_grad_norm_(model.trainable(), cfg.max_grad_norm)
                opt.step()
                kls.append(kl_sum / denom)
                losses.append(loss_sum)
                clips.append(clip_sum / denom)
                stats.optimizer_steps += 1
        opt.zero_grad(set_to_none=True)  # the gradients are the size of the adapter: free them
        self.versions[adapter] = version + 1
        stats.kl, stats.loss = kls[0], float(np.mean(losses))
        stats.clip_fraction = float(np.mean(clips))
        stats.extra = {"kl_last": kls[-1]}
        stats.version = version + 1
        stats.seconds = time.perf_counter() - started
        if not math.isfinite(stats.loss):
            raise FloatingPointError(f"GRPO loss became {stats.loss} on {adapter!r}")
        return stats

    def kl(self, samples: Sequence[Sample]) -> float:
        """Mean per-token KL (k3) of the current adapter against the base on ``samples``.

        Evaluated without dropout and without any update: a diagnostic of how far the adapter
        has moved from the base model on these completions. It takes the same
        completion-only, minibatched path as :meth:`step`.
        """
        import torch  # optional `local` extra (torch), loaded on use

        adapters = {s.adapter for s in samples}
        if len(adapters) != 1:
            raise ValueError("KL is measured for one adapter at a time")
        model = self.model
        model.activate(adapters.pop())
        was_training = model.peft.training
        model.peft.eval()
        total = tokens = 0.0
        try:
            with torch.no_grad():
                for _, (ids, attn, cmask, _old) in self._minibatches(samples):
                    lp = self._logprobs(ids, attn, cmask)
                    with model.reference():
                        ref = self._logprobs(ids, attn, cmask)
                    delta = ref - lp
                    total += float(((torch.exp(delta) - delta - 1) * cmask).sum().item())
                    tokens += float(cmask.sum().item())
        finally:
            model.peft.train(was_training)
        return total / max(tokens, 1.0)

    # ------------------------------------------------------------------ state

    def state_dict(self) -> dict[str, Any]:
        """Optimiser states, adapter versions and the random stream (for exact resume)."""
        return {
            "optimizers": {k: o.state_dict() for k, o in self.optimizers.items()},
            "versions": dict(self.versions),
            "rng": self.rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Inverse of :meth:`state_dict` (the adapters' weights are loaded separately)."""
        for name, opt_state in state["optimizers"].items():
            self.optimizers[name].load_state_dict(opt_state)
        self.versions = {k: int(v) for k, v in state["versions"].items()}
        self.rng.bit_generator.state = state["rng"]
