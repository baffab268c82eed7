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
* **Several processes, one update.** Under ``accelerate launch`` (or ``torchrun``) with more
  than one process, every process gets the same global batch, computes the advantages on all
  of it, trains on its shard, and DDP averages the active adapter's gradients, so the step
  equals the one-process step on the whole batch (see :mod:`.distributed` for how and why).
  In one process none of that code runs.

Randomness: the trainer's own ``numpy`` generator seeds a ``torch.Generator`` for sampling and,
inside ``torch.random.fork_rng``, the dropout masks of each update (per rank, with several
processes); the caller's global torch stream is never advanced, and :meth:`state_dict`
restores all of it. The data types and the scoring math live in :mod:`.grpo_batch`.
"""

from __future__ import annotations

import hashlib
import math
import time
from collections.abc import Sequence
from contextlib import nullcontext
from typing import Any, Literal

import numpy as np

from cosplay_agents.core.seeding import derive_seed
from cosplay_agents.training.optim.adapters import AdapterModel
from cosplay_agents.training.optim.distributed import DataParallel
from cosplay_agents.training.optim.grpo_batch import (
    Sample,
    StalePolicyError,
    StepStats,
    completion_logprobs,
    draw_completions,
    group_advantages,
    length_pieces,
    pad_batch,
    scorer_module,
)
from cosplay_agents.training.optim.grpo_config import GRPOConfig

__all__ = ["GRPOTrainer", "Sample", "StalePolicyError", "StepStats", "group_advantages"]


class GRPOTrainer:
    """Samples groups of completions and applies clipped GRPO updates to one adapter at a time.

    Args:
        model: the base model with its adapters. config: GRPO settings (see
        :func:`~cosplay_agents.training.optim.grpo_config.game_schedule`). seed: seed of the
        trainer's own random stream (the same on every process). parallel: the processes of a
        data-parallel run; ``"auto"`` (default) reads them from
            the launcher's environment (:meth:`DataParallel.from_environment`: ``None`` in a
            single process); ``None`` forces one-process training.
    """

    def __init__(
        self,
        model: AdapterModel,
        config: GRPOConfig = GRPOConfig(),  # noqa: B008 (frozen)
        seed: int = 0,
        *,
        parallel: DataParallel | Literal["auto"] | None = "auto",
    ) -> None:
        import torch  # optional `local` extra (torch), loaded on use

        self.model = model
        self.config = config
        if isinstance(parallel, str):
            if parallel != "auto":
                raise ValueError(f"parallel is 'auto', None or a DataParallel, not {parallel!r}")
            parallel = DataParallel.from_environment()
        self.parallel = parallel
        if self.parallel is not None:
            self.parallel.check_device(model)
        self._scorer: Any = None  # the module DDP wraps (built on the first parallel step)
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
        greedy: bool = False,
    ) -> list[Sample]:
        """Draw ``n`` (default ``group_size``) completions of one prompt with ``adapter``.

        ``seed`` fixes this call's sampling stream (a policy seed, so evaluation episodes are
        reproducible in any order); without it the draw comes from the trainer's own stream
        (checkpointed, so a resumed run draws the same). ``max_new_tokens`` lowers the
        configured length cap for this call. ``greedy`` decodes the most likely reply instead
        of sampling at the configured temperature (evaluation; such samples are not for
        training).
        """
        import torch  # optional `local` extra (torch), loaded on use

        cfg = self.config
        n = cfg.group_size if n is None else n
        limit = (
            cfg.max_new_tokens
            if max_new_tokens is None
            else min(max_new_tokens, cfg.max_new_tokens)
        )
        self.model.activate(adapter)
        gen = torch.Generator(device="cpu").manual_seed(self._seed() if seed is None else seed)
        temperature = 0.0 if greedy else cfg.temperature
        tokens, lps = draw_completions(self.model, prompt_ids, n, limit, temperature, gen)
        version = self.versions[adapter]
        return [
            Sample(list(prompt_ids), tokens[i], lps[i], group or "g", adapter, version)
            for i in range(n)
        ]

    # ------------------------------------------------------------------ update

    def _batch(self, samples: Sequence[Sample]) -> tuple[Any, Any, Any, Any]:
        """:func:`~.grpo_batch.pad_batch` of ``samples`` on the model's device."""
        return pad_batch(samples, self.model.tokenizer.pad_token_id or 0, self.model.device)

    def _minibatches(self, samples: Sequence[Sample]) -> list[tuple[list[int], Any]]:
        """``(indices, _batch(...))`` per minibatch of ``samples``, similar lengths together."""
        pieces = length_pieces(samples, self.config.minibatch)
        return [(p, self._batch([samples[i] for i in p])) for p in pieces]

    def _logprobs(self, ids: Any, attn: Any, mask: Any = None) -> Any:
        """:func:`~.grpo_batch.completion_logprobs` of the model as it is now (mask: see there).

        Training and :meth:`kl` always pass the completion mask; without one every real next
        token is scored (a diagnostic).
        """
        decoder, head = self.model.split_lm()
        return completion_logprobs(decoder, head, ids, attn, mask, self.config.temperature)

    def _shard(self, batch: Sequence[Sample]) -> list[int]:
        """The indices of ``batch`` this process trains on (all of them in one process)."""
        if self.parallel is None:
            return list(range(len(batch)))
        return self.parallel.shard([len(s.prompt_ids) + len(s.completion_ids) for s in batch])

    def _agree(self, samples: Sequence[Sample], advantages: Any) -> None:
        """With several processes: check they were all given the same batch.

        Done first thing, so a rank handed a different batch cannot fail a check alone (and
        leave the others waiting in a collective): all raise, or none.
        """
        if self.parallel is None:
            return
        h = hashlib.blake2b(repr(None if advantages is None else list(advantages)).encode())
        for s in samples:
            row = (s.adapter, s.version, s.group, s.reward, s.prompt_ids, s.completion_ids)
            h.update(repr((row, s.logprobs)).encode())
        self.parallel.agree("batch", h.hexdigest())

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
        self._agree(samples, advantages)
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
        mine = self._shard(batch)  # advantages came from the whole batch: now take a shard
        local, local_adv = [batch[i] for i in mine], [kept_adv[i] for i in mine]
        pieces = []  # (ids, attn, cmask, old, advantages [m, 1], reference log-probs)
        model.activate(adapter)
        with torch.no_grad(), model.reference():
            for idx, (ids, attn, cmask, old) in self._minibatches(local):
                a = torch.tensor([local_adv[i] for i in idx], device=model.device).unsqueeze(1)
                pieces.append((ids, attn, cmask, old, a, self._logprobs(ids, attn, cmask)))
        if not pieces:  # an empty shard still joins the all-reduce, with a zero-weight pass
            ids, attn, cmask, old = self._batch(batch[:1])
            zero = torch.zeros_like(cmask)
            pieces.append((ids, attn, zero, old, torch.zeros((1, 1), device=ids.device), zero))
        tokens = sum(len(s.completion_ids) for s in batch)  # what the masks mark, all ranks
        stats.tokens = tokens
        kls, losses, clips = self._epochs(adapter, pieces, max(tokens, 1))
        self.versions[adapter] = version + 1
        stats.kl, stats.loss = kls[0], float(np.mean(losses))
        stats.clip_fraction = float(np.mean(clips))
        stats.optimizer_steps = len(losses)
        stats.extra = {"kl_last": kls[-1]}
        if self.parallel is not None:
            stats.extra["processes"] = float(self.parallel.world)
        stats.version = version + 1
        stats.seconds = time.perf_counter() - started
        if not math.isfinite(stats.loss):
            raise FloatingPointError(f"GRPO loss became {stats.loss} on {adapter!r}")
        return stats

    def _epochs(
        self, adapter: str, pieces: list[tuple[Any, ...]], denom: int
    ) -> tuple[list[float], list[float], list[float]]:
        """The update's epochs over this process's ``pieces``: per-epoch KL, loss, clip rate.

        ``denom`` is the whole batch's completion-token count. In one process each piece's
        loss is its tokens' sum over ``denom``. With several, the forward goes through the
        adapter's DDP, the loss is multiplied by the number of processes (DDP averages), all
        pieces but the last accumulate under ``no_sync``, and the statistics are summed over
        the processes, so every number equals the one-process one.
        """
        import torch  # optional `local` extra (torch), loaded on use

        cfg, model, par = self.config, self.model, self.parallel
        opt = self.optimizers[adapter]
        forward, world, ddp = self._logprobs, 1, None
        if par is not None:
            if self._scorer is None:
                self._scorer = scorer_module(model, cfg.temperature)
            ddp = forward = par.wrap(adapter, self._scorer)
            world = par.world
        scale = denom if par is None else denom / world
        kls, losses, clips = [], [], []
        with model.fork_rng():
            seed = self._seed()
            torch.manual_seed(seed if par is None else derive_seed(seed, "rank", par.rank))
            model.peft.train()
            for _ in range(cfg.epochs):
                opt.zero_grad(set_to_none=True)
                loss_sum = kl_sum = clip_sum = 0.0
                for k, (ids, attn, mask, old, a, ref) in enumerate(pieces):
                    last = k == len(pieces) - 1
                    with nullcontext() if par is None else par.accumulate(ddp, sync=last):
                        lp = forward(ids, attn, mask)
                        ratio = torch.exp(lp - old)
                        clipped = torch.clamp(ratio, 1 - cfg.clip, 1 + cfg.clip)
                        surrogate = -torch.minimum(ratio * a, clipped * a)
                        delta = ref - lp
                        kl = torch.exp(delta) - delta - 1
                        part = ((surrogate + cfg.kl_coef * kl) * mask).sum() / scale
                        part.backward()
                    loss_sum += float(part.item()) / world
                    kl_sum += float((kl.detach() * mask).sum().item())
                    out_of_range = ((ratio.detach() - clipped.detach()).abs() > 1e-8).float()
                    clip_sum += float((out_of_range * mask).sum().item())
                if par is not None:
                    loss_sum, kl_sum, clip_sum = par.sum([loss_sum, kl_sum, clip_sum])
                torch.nn.utils.clip_grad_norm_(model.trainable(), cfg.max_grad_norm)
                opt.step()
                kls.append(kl_sum / denom)
                losses.append(loss_sum)
                clips.append(clip_sum / denom)
        opt.zero_grad(set_to_none=True)  # the gradients are the size of the adapter: free them
        return kls, losses, clips

    def kl(self, samples: Sequence[Sample]) -> float:
        """Mean per-token KL (k3) of the current adapter against the base on ``samples``.

        Evaluated without dropout and without any update: a diagnostic of how far the adapter
        has moved from the base model on these completions. It takes the same
        completion-only, minibatched path as :meth:`step` (with several processes, on each
        one's shard, the sums then added over the processes).
        """
        import torch  # optional `local` extra (torch), loaded on use

        self._agree(samples, None)
        adapters = {s.adapter for s in samples}
        if len(adapters) != 1:
            raise ValueError("KL is measured for one adapter at a time")
        model = self.model
        model.activate(adapters.pop())
        was_training = model.peft.training
        model.peft.eval()
        total = tokens = 0.0
        local = [samples[i] for i in self._shard(samples)]
        try:
            with torch.no_grad():
                for _, (ids, attn, cmask, _old) in self._minibatches(local):
                    lp = self._logprobs(ids, attn, cmask)
                    with model.reference():
                        ref = self._logprobs(ids, attn, cmask)
                    delta = ref - lp
                    total += float(((torch.exp(delta) - delta - 1) * cmask).sum().item())
                    tokens += float(cmask.sum().item())
        finally:
            model.peft.train(was_training)
        if self.parallel is not None:
            total, tokens = self.parallel.sum([total, tokens])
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
