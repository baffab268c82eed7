"""GRPO's bounded-memory update equals the full computation it replaces (tiny model, CPU).

The trainer takes log-probabilities at completion positions only and accumulates gradients
over minibatches. These tests pin both halves against the straightforward computation: a
full-vocabulary ``log_softmax`` over every position of the whole batch (the previous
implementation, written out here), and they check that the LM head never sees a prompt
position.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

PROMPTS = (
    "Legal actions: 0. up 1. down 2. left 3. right",
    "Score: 128",
    "REASONING: merge the tiles toward the corner. Board: 2 4 8 16",
)


@pytest.fixture(autouse=True)
def _one_torch_thread() -> Iterator[None]:
    """One torch thread: on a shared 2-core machine two threads spin-wait on each other over
    the tiny model's small ops and a step becomes ~100x slower (measured: 10.6 s vs 0.1 s)."""
    try:
        import torch
    except ImportError:
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _build(minibatch: int | None, epochs: int = 1) -> tuple[Any, Any]:
    """Tiny model with a non-zero ``action_taking`` adapter (so policy != reference)."""
    torch = pytest.importorskip("torch")
    from cosplay_agents.training.optim.adapters import AdapterModel, LoraSettings
    from cosplay_agents.training.optim.grpo import GRPOTrainer
    from cosplay_agents.training.optim.grpo_config import GRPOConfig
    from cosplay_agents.training.optim.models import tiny_causal_lm

    model, tok = tiny_causal_lm(seed=0)
    am = AdapterModel(model, tok, settings=LoraSettings(r=8, alpha=16, dropout=0.0))
    gen = torch.Generator().manual_seed(7)
    with torch.no_grad():
        for _, p in sorted(am.parameters("action_taking").items()):
            p.normal_(0.0, 0.05, generator=gen)
    cfg = GRPOConfig(
        lr=1e-2,
        epochs=epochs,
        temperature=0.8,
        max_new_tokens=6,
        group_size=3,
        minibatch=minibatch,
        max_grad_norm=1e9,  # no clipping: compare raw gradients
    )
    return am, GRPOTrainer(am, cfg, seed=0)


def _samples(am: Any, trainer: Any) -> list[Any]:
    """Three groups of three, prompts of different lengths; old log-probs shifted off-policy."""
    out = []
    for j, text in enumerate(PROMPTS):
        for k, s in enumerate(trainer.sample("action_taking", am.tokenizer(text).input_ids)):
            s.group, s.reward = f"g{j}", float((k + j) % 3)
            s.logprobs = [lp + 0.3 * (-1) ** (k + t) for t, lp in enumerate(s.logprobs)]
            out.append(s)
    assert len({len(s.prompt_ids) + len(s.completion_ids) for s in out}) > 1  # padding happens
    return out


def _full_logprobs(am: Any, ids: Any, attn: Any, temperature: float) -> Any:
    """Reference: the model's own logits, log_softmax over the whole vocabulary everywhere."""
    import torch

    logits = am.peft(input_ids=ids, attention_mask=attn).logits[:, :-1].float()
    logp = torch.log_softmax(logits / temperature, dim=-1)
    return logp.gather(2, ids[:, 1:].unsqueeze(2)).squeeze(2)


def _old_loss(am: Any, trainer: Any, samples: list[Any]) -> Any:
    """The previous update's loss: whole batch, full vocabulary, token mean."""
    import torch

    from cosplay_agents.training.optim.grpo import group_advantages

    cfg = trainer.config
    adv, _ = group_advantages([s.reward for s in samples], [s.group for s in samples])
    a = torch.tensor(adv, dtype=torch.float32).unsqueeze(1)
    ids, attn, cmask, old = trainer._batch(samples)
    am.activate("action_taking")
    with torch.no_grad(), am.reference():
        ref = _full_logprobs(am, ids, attn, cfg.temperature)
    am.peft.train()
    lp = _full_logprobs(am, ids, attn, cfg.temperature)
    ratio = torch.exp(lp - old)
    clipped = torch.clamp(ratio, 1 - cfg.clip, 1 + cfg.clip)
    surrogate = -torch.minimum(ratio * a, clipped * a)
    delta = ref - lp
    kl = torch.exp(delta) - delta - 1
    return ((surrogate + cfg.kl_coef * kl) * cmask).sum() / cmask.sum()


def _close(a: Any, b: Any, rel: float = 1e-4) -> bool:
    """Equal up to float32 reassociation: the error is relative to the tensor's own scale."""
    return float((a - b).abs().max()) <= rel * max(float(b.abs().max()), 1e-12)


def _spy_gradients(am: Any, trainer: Any) -> list[dict[str, Any]]:
    """Record the adapter's gradients each time its optimiser steps."""
    opt = trainer.optimizers["action_taking"]
    real_step, seen = opt.step, []

    def step(*args: Any, **kwargs: Any) -> Any:
        seen.append({n: p.grad.clone() for n, p in am.parameters("action_taking").items()})
        return real_step(*args, **kwargs)

    opt.step = step
    return seen


@pytest.mark.local
def test_completion_logprobs_equal_full_vocabulary_log_softmax() -> None:
    torch = pytest.importorskip("torch")
    am, trainer = _build(minibatch=2)
    samples = _samples(am, trainer)
    ids, attn, cmask, _ = trainer._batch(samples)
    t = trainer.config.temperature
    am.peft.train()
    new = trainer._logprobs(ids, attn, cmask)
    full = _full_logprobs(am, ids, attn, t) * cmask
    assert new.shape == full.shape == cmask.shape
    assert torch.allclose(new, full, atol=1e-5, rtol=1e-5)
    assert bool((new[cmask == 0] == 0).all())
    params = list(am.parameters("action_taking").values())
    g_new = torch.autograd.grad(new.sum(), params)
    g_full = torch.autograd.grad(full.sum(), params)
    for a, b in zip(g_new, g_full, strict=True):
        assert _close(a, b)
    with torch.no_grad(), am.reference():  # the KL reference takes the same path
        ref_new = trainer._logprobs(ids, attn, cmask)
        ref_full = _full_logprobs(am, ids, attn, t) * cmask
    assert torch.allclose(ref_new, ref_full, atol=1e-5, rtol=1e-5)
    assert not torch.allclose(ref_new, new.detach(), atol=1e-3)  # the adapter does matter


@pytest.mark.local
def test_minibatched_step_equals_whole_batch_and_old_loss() -> None:
    pytest.importorskip("torch")
    am_old, trainer_old = _build(minibatch=None)
    samples = _samples(am_old, trainer_old)
    params = am_old.parameters("action_taking")
    loss = _old_loss(am_old, trainer_old, samples)
    loss.backward()
    expected = {n: p.grad.clone() for n, p in params.items()}

    runs = {}
    for mb in (None, 2):
        am, trainer = _build(minibatch=mb, epochs=2)
        grads = _spy_gradients(am, trainer)
        stats = trainer.step(samples)
        weights = {n: p.detach().clone() for n, p in am.parameters("action_taking").items()}
        runs[mb] = (stats, grads, weights)
    whole, mini = runs[None], runs[2]
    assert whole[0].optimizer_steps == mini[0].optimizer_steps == 2  # one step per epoch
    assert whole[0].tokens == mini[0].tokens == sum(len(s.completion_ids) for s in samples)
    for name, grad in expected.items():  # first epoch: the old loss's gradient
        assert _close(whole[1][0][name], grad), name
        assert _close(mini[1][0][name], grad), name
    for epoch in range(2):
        for name in expected:
            a, b = whole[1][epoch][name], mini[1][epoch][name]
            assert _close(a, b), (epoch, name)
    for name in expected:
        assert _close(whole[2][name], mini[2][name]), name
    assert mini[0].loss == pytest.approx(whole[0].loss, rel=1e-4, abs=1e-7)
    assert mini[0].kl == pytest.approx(whole[0].kl, rel=1e-4, abs=1e-9)
    assert mini[0].kl > 0.0 and mini[0].clip_fraction > 0.0  # the check is not vacuous
    assert mini[0].clip_fraction == pytest.approx(whole[0].clip_fraction)


@pytest.mark.local
def test_lm_head_sees_completion_positions_only() -> None:
    pytest.importorskip("torch")
    am, trainer = _build(minibatch=2, epochs=2)
    samples = _samples(am, trainer)
    am.split_lm()  # the one-time two-token probe that checks the split, before hooks
    causal = am.peft.get_base_model()
    vocab = causal.config.vocab_size
    head_rows: list[int] = []
    decoder_batches: list[int] = []

    def on_head(_module: Any, inputs: tuple[Any, ...], output: Any) -> None:
        assert inputs[0].dim() == 2  # [positions, hidden]: no [batch, sequence, ...] at all
        assert tuple(output.shape) == (inputs[0].shape[0], vocab)
        head_rows.append(int(inputs[0].shape[0]))

    def on_decoder(_module: Any, _args: Any, kwargs: dict[str, Any]) -> None:
        decoder_batches.append(int(kwargs["input_ids"].shape[0]))

    full_calls: list[int] = []
    hooks = [
        causal.get_output_embeddings().register_forward_hook(on_head),
        causal.get_decoder().register_forward_pre_hook(on_decoder, with_kwargs=True),
        causal.register_forward_hook(lambda *_: full_calls.append(1)),
    ]
    try:
        stats = trainer.step(samples)
        tokens = sum(len(s.completion_ids) for s in samples)  # the +1 shift: one row per token
        pieces = [
            sum(len(samples[i].completion_ids) for i in idx)
            for idx, _ in trainer._minibatches(samples)
        ]
        assert stats.tokens == tokens
        assert head_rows == pieces * 3  # reference pass, then each of the two epochs
        assert max(decoder_batches) == 2 and len(decoder_batches) == 3 * len(pieces)
        head_rows.clear()
        trainer.kl(samples)
        assert sum(head_rows) == 2 * tokens  # policy and reference, completions only
        assert not full_calls  # the model's full forward (all-position logits) never ran
    finally:
        for h in hooks:
            h.remove()


@pytest.mark.local
def test_model_with_post_processed_logits_is_refused() -> None:
    torch = pytest.importorskip("torch")
    am, trainer = _build(minibatch=2)
    causal = am.peft.get_base_model()

    def softcap(_module: Any, _inputs: Any, output: Any) -> Any:
        output.logits = torch.tanh(output.logits / 2.0) * 2.0  # like Gemma-2's soft-capping
        return output

    handle = causal.register_forward_hook(softcap)
    try:
        ids = torch.tensor([[1, 2, 3]])
        with pytest.raises(ValueError, match="post-processes"):
            trainer._logprobs(ids, torch.ones_like(ids))
    finally:
        handle.remove()


def test_minibatch_must_be_positive() -> None:
    from cosplay_agents.training.optim.grpo_config import GRPOConfig

    with pytest.raises(ValueError, match="minibatch"):
        GRPOConfig(minibatch=0)
    assert GRPOConfig(minibatch=None).minibatch is None
