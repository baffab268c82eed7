"""Cold-start supervised fine-tuning of the adapters from teacher (prompt, reply) pairs.

The teacher is any policy rendered into the agent's prompt/reply format: for the decision adapters,
:class:`~cosplay_agents.training.rollout.episodes.TeacherAgent` around a scripted baseline, or the
recorded calls of a strong OpenAI-compatible model's harness run; for the skill-bank adapters, the
deterministic pipeline's own decisions (:mod:`cosplay_agents.training.rollout.bank_teacher`). Unlike
the reference code, the loss covers only the reply tokens: the prompt is given, not something to
imitate. The LM head runs at the reply positions only
(:meth:`~cosplay_agents.training.optim.adapters.AdapterModel.split_lm`), so a batch never holds a
``[batch, width, vocab]`` tensor, and an example over ``max_length`` is left out with a warning,
never cut: a prompt cut from the left loses the rules and the state.

The decision is one or two tokens of a ~20-token reply (``INTENTION: ...`` then ``ACTION: n``):
in a plain token mean it is a small share of the loss, and the embedded model learns the format
and the intention long before the move (``docs/training.md``). ``decision_weight`` makes the
tokens after the reply's last decision label (``ACTION:``, or ``SKILL:`` for a skill choice)
count that many times as much in the mean.

Memory: a step of ``batch_size`` examples runs as forward/backward passes of ``minibatch``
examples with gradients accumulated, each pass weighted by its share of the batch's reply
tokens, so the update is the whole batch's mean reply loss while the activations are one
minibatch's. On CPU, padded batches also take attention's materialising path, which is why
the default is one example per pass: SmolLM2-135M on ~690-token prompts peaks at 9.0 GB RSS
with four examples per pass and 4.3 GB with one (2.8 GB with ``activation_checkpointing``;
``benchmarks/sft_memory.py``).
"""

from __future__ import annotations

import warnings
from collections.abc import Collection, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from cosplay_agents.core.adapters import DEFAULT_ADAPTERS, AdapterMap
from cosplay_agents.core.records import DecisionRecord
from cosplay_agents.core.trajectory import Trajectory
from cosplay_agents.training.optim.adapters import AdapterModel

SYSTEM = "You play a game. Follow the answer format the user asks for."

__all__ = [
    "SYSTEM",
    "SFTConfig",
    "SFTExample",
    "encode",
    "examples_from_trajectories",
    "reply_loss",
    "reply_weights",
    "train_sft",
]


@dataclass(frozen=True)
class SFTExample:
    """One teacher decision: which adapter learns it, the user prompt and the reply."""

    adapter: str
    prompt: str
    reply: str
    system: str = SYSTEM
    messages: tuple[tuple[str, str], ...] = ()


@dataclass(frozen=True)
class SFTConfig:
    """Cold-start settings (the paper's: lr 2e-4, 3 epochs, batch 4, sequences up to 2048).

    Attributes:
        lr: AdamW learning rate.
        epochs: passes over the examples.
        batch_size: examples per optimiser step.
        max_length: the most prompt + reply tokens of an example; longer ones are left out
            (with a warning), never cut.
        seed: shuffling seed.
        minibatch: examples per forward/backward pass (gradients accumulate over the
            batch; the update does not depend on it, only the peak memory and the speed).
        activation_checkpointing: recompute each decoder layer's activations in the
            backward pass instead of keeping them (less memory, about a quarter slower).
        decision_weight: the loss weight of a reply's decision tokens (those after the last
            of its ``decision_labels``) relative to its other tokens; 1: a plain token mean.
        decision_labels: what precedes the decision in a reply (the action and the skill
            choice formats); a reply without any is weighted evenly.
    """

    lr: float = 2e-4
    epochs: int = 3
    batch_size: int = 4
    max_length: int = 2048
    seed: int = 0
    minibatch: int = 1
    activation_checkpointing: bool = False
    decision_weight: float = 1.0
    decision_labels: tuple[str, ...] = ("ACTION:", "SKILL:")

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size", "minibatch"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"SFTConfig.{name} must be a positive integer, got {value!r}")
        weight = self.decision_weight
        if isinstance(weight, bool) or not isinstance(weight, int | float) or not weight > 0:
            raise ValueError(f"SFTConfig.decision_weight must be a number > 0, got {weight!r}")
        if not self.decision_labels or not all(self.decision_labels):
            raise ValueError("SFTConfig.decision_labels must be non-empty strings")


class _Encoded(NamedTuple):
    """An example's token ids, how many are prompt, and the loss weight of each reply token."""

    ids: list[int]
    prompt_len: int
    weights: list[float]


def encode(tokenizer: Any, example: SFTExample, max_length: int) -> tuple[list[int], int]:
    """Token ids of prompt + reply + end-of-turn, and how many of them are prompt.

    Raises:
        ValueError: more than ``max_length`` tokens (0: no limit).
    """
    messages = [{"role": r, "content": c} for r, c in example.messages] or [
        {"role": "system", "content": example.system},
        {"role": "user", "content": example.prompt},
    ]
    prompt = tokenizer.apply_chat_template(messages, add_generation_prompt=True, tokenize=True)
    if not isinstance(prompt, list):
        prompt = list(prompt["input_ids"])
    reply = tokenizer(example.reply, add_special_tokens=False).input_ids + [tokenizer.eos_token_id]
    if max_length and len(prompt) + len(reply) > max_length:
        raise ValueError(
            f"an SFT example for adapter {example.adapter!r} has {len(prompt) + len(reply)} "
            f"tokens, over max_length={max_length}"
        )
    return list(prompt) + reply, len(prompt)


def reply_weights(tokenizer: Any, reply: str, labels: Sequence[str], weight: float) -> list[float]:
    """Loss weights of ``reply``'s tokens and its end-of-turn.

    ``weight`` on each token that holds a character after the last of the ``labels`` in the
    reply, 1 on the others (all 1 in a reply with none of them).

    Raises:
        ValueError: ``weight`` is not 1 and the tokenizer gives no character offsets.
    """
    found = [reply.rindex(label) + len(label) for label in labels if label in reply]
    if weight == 1.0 or not found:
        count = len(tokenizer(reply, add_special_tokens=False).input_ids)
        return [1.0] * (count + 1)
    start = max(found)
    try:
        spans = tokenizer(reply, add_special_tokens=False, return_offsets_mapping=True)
        offsets = spans["offset_mapping"]
    except (NotImplementedError, KeyError) as err:
        raise ValueError(
            "SFTConfig.decision_weight other than 1 needs a tokenizer with character offsets "
            f"(a fast tokenizer); {type(tokenizer).__name__} gives none"
        ) from err
    return [weight if end > start else 1.0 for _, end in offsets] + [1.0]


def _encode_all(
    tokenizer: Any,
    examples: Sequence[SFTExample],
    max_length: int,
    decision: tuple[Sequence[str], float] = ((), 1.0),
) -> list[_Encoded]:
    """:func:`encode` of each example, with its reply's loss weights; over-long ones left out.

    ``decision`` is the labels and weight of :func:`reply_weights`; the examples over
    ``max_length`` are left out with one warning.
    """
    out, too_long = [], 0
    for ex in examples:
        try:
            ids, prompt_len = encode(tokenizer, ex, max_length)
        except ValueError:
            too_long += 1
            continue
        labels, weight = decision
        weights = (
            reply_weights(tokenizer, ex.reply, labels, weight)
            if weight != 1.0
            else [1.0] * (len(ids) - prompt_len)  # even: no second tokenization
        )
        out.append(_Encoded(ids, prompt_len, weights))
    if too_long:
        warnings.warn(
            f"{too_long} of {len(examples)} SFT examples are over max_length={max_length} "
            "tokens and were left out (prompts are never cut)",
            stacklevel=3,
        )
    return out


def _reply_loss(model: AdapterModel, ids: Any, attn: Any, labels: Any, weights: Any) -> Any:
    """Weighted mean next-token cross-entropy over the labelled (reply) positions.

    With even weights, equal to the model's own ``labels=`` loss, with the LM head applied to
    those rows only.
    """
    import torch  # optional `local` extra (torch), loaded on use

    decoder, head = model.split_lm()
    hidden = decoder(input_ids=ids, attention_mask=attn, use_cache=False).last_hidden_state
    targets = labels[:, 1:]
    where = targets != -100
    logits = head(hidden[:, :-1][where]).float()
    losses = torch.nn.functional.cross_entropy(logits, targets[where], reduction="none")
    weight = weights[:, 1:][where]
    return (losses * weight).sum() / weight.sum()


def examples_from_trajectories(
    trajectories: Iterable[Trajectory],
    adapter: str = str(DEFAULT_ADAPTERS.action),
    adapters: AdapterMap = DEFAULT_ADAPTERS,
    functions: Collection[str] | None = None,
) -> list[SFTExample]:
    """Every recorded (prompt, completion) of the trajectories, as SFT examples.

    A decision-agent step (its :class:`~cosplay_agents.core.records.DecisionRecord`) gives
    one example per model call, for the adapter ``adapters`` names for the call's function
    (an ``action`` call trains the action adapter, a ``skill_selection`` call the retrieval
    adapter) with the exact chat messages; another step with a plain string ``prompt`` and
    ``completion`` in its extras gives one example for ``adapter``. ``functions`` keeps
    only the calls serving those functions (and drops the plain-prompt steps).
    """
    out = []
    for traj in trajectories:
        for step in traj.steps:
            record = DecisionRecord.from_extras(step.extras)
            if record is not None:
                for call in record.calls:
                    if functions is not None and call.function not in functions:
                        continue
                    name = adapters.adapter_for(call.function) if call.function else None
                    if name and call.completion:
                        msgs = tuple((m["role"], m["content"]) for m in call.messages)
                        out.append(SFTExample(name, msgs[-1][1], call.completion, messages=msgs))
                continue
            prompt, reply = step.extras.get("prompt"), step.extras.get("completion")
            if functions is None and isinstance(prompt, str) and isinstance(reply, str) and reply:
                out.append(SFTExample(adapter, prompt, reply))
    return out


def _pack(chunk: Sequence[_Encoded], pad: int, device: Any) -> tuple[Any, Any, Any, Any]:
    """Right-padded ids, attention mask, labels and loss weights.

    Labels are ``-100`` and weights 0 on the prompt and the padding.
    """
    import torch  # optional `local` extra (torch), loaded on use

    width = max(len(e.ids) for e in chunk)
    ids = torch.full((len(chunk), width), pad, dtype=torch.long)
    labels = torch.full((len(chunk), width), -100, dtype=torch.long)
    weights = torch.zeros((len(chunk), width), dtype=torch.float32)
    attn = torch.zeros((len(chunk), width), dtype=torch.long)
    for i, (seq, n_prompt, reply_weight) in enumerate(chunk):
        ids[i, : len(seq)] = torch.tensor(seq)
        attn[i, : len(seq)] = 1
        labels[i, n_prompt : len(seq)] = torch.tensor(seq[n_prompt:])
        weights[i, n_prompt : len(seq)] = torch.tensor(reply_weight)
    return ids.to(device), attn.to(device), labels.to(device), weights.to(device)


def reply_loss(
    model: AdapterModel, examples: Sequence[SFTExample], max_length: int = 2048
) -> float:
    """Mean reply-token cross-entropy of ``examples`` under each example's adapter (no dropout).

    The quantity SFT minimises (with even token weights), measured without changing
    anything: how well the adapters already reproduce the teacher's replies.

    Raises:
        ValueError: no examples.
    """
    import torch  # optional `local` extra (torch), loaded on use

    if not examples:
        raise ValueError("reply_loss needs at least one example")
    pad = model.tokenizer.pad_token_id or 0
    active, was_training = model.active, model.peft.training
    model.peft.eval()
    losses = []
    try:
        with torch.no_grad():
            for ex in examples:
                model.activate(ex.adapter)
                for encoded in _encode_all(model.tokenizer, [ex], max_length):
                    packed = _pack([encoded], pad, model.device)
                    losses.append(float(_reply_loss(model, *packed).item()))
    finally:
        model.activate(active)
        model.peft.train(was_training)
    if not losses:
        raise ValueError(f"every example is over max_length={max_length} tokens")
    return float(np.mean(losses))


def train_sft(
    model: AdapterModel,
    examples: Sequence[SFTExample],
    config: SFTConfig = SFTConfig(),  # noqa: B008 (frozen)
) -> dict[str, list[float]]:
    """Fine-tune each adapter on its examples; returns adapter -> mean loss per epoch.

    Each adapter has its own fresh AdamW and only it is trainable while its examples run, so
    cold start obeys the same one-adapter-per-update rule as GRPO. Shuffling uses a local
    ``numpy`` generator; torch's global stream is forked, so callers' randomness is untouched.
    """
    import torch  # optional `local` extra (torch), loaded on use

    rng = np.random.default_rng(config.seed)
    by_adapter: dict[str, list[SFTExample]] = {}
    for ex in examples:
        by_adapter.setdefault(ex.adapter, []).append(ex)
    history: dict[str, list[float]] = {}
    pad = model.tokenizer.pad_token_id or 0
    for name in sorted(by_adapter):
        model.activate(name)
        decision = (config.decision_labels, float(config.decision_weight))
        encoded = _encode_all(model.tokenizer, by_adapter[name], config.max_length, decision)
        if not encoded:
            continue
        opt = torch.optim.AdamW(model.trainable(), lr=config.lr, weight_decay=0.0)
        history[name] = []
        with model.fork_rng(), _checkpointing(model, config.activation_checkpointing):
            torch.manual_seed(config.seed)
            model.peft.train()
            for _ in range(config.epochs):
                losses = []
                order = rng.permutation(len(encoded))
                for lo in range(0, len(order), config.batch_size):
                    batch = [encoded[i] for i in order[lo : lo + config.batch_size]]
                    opt.zero_grad(set_to_none=True)
                    losses.append(_accumulate(model, batch, config.minibatch, pad))
                    torch.nn.utils.clip_grad_norm_(model.trainable(), 1.0)
                    opt.step()
                history[name].append(float(np.mean(losses)))
    return history


@contextmanager
def _checkpointing(model: AdapterModel, on: bool) -> Iterator[None]:
    """Activation checkpointing of the base model's decoder layers while SFT runs, if ``on``."""
    base = model.peft.get_base_model()
    if not on:
        yield
        return
    # transformers 5 renamed it; 4.x has only the old name
    enable = getattr(base, "activation_checkpointing_enable", base.gradient_checkpointing_enable)
    disable = getattr(base, "activation_checkpointing_disable", base.gradient_checkpointing_disable)
    enable({"use_reentrant": False})
    try:
        yield
    finally:
        disable()


def _accumulate(model: AdapterModel, batch: Sequence[_Encoded], minibatch: int, pad: int) -> float:
    """Backpropagate ``batch``'s mean reply loss in passes of ``minibatch``; returns the loss.

    Each pass's mean is weighted by its share of the batch's reply-token weight, so the summed
    gradient is the one of the whole batch's weighted token mean.
    """
    total = sum(sum(e.weights) for e in batch)
    loss_sum = 0.0
    for lo in range(0, len(batch), minibatch):
        chunk = batch[lo : lo + minibatch]
        share = sum(sum(e.weights) for e in chunk) / total
        loss = _reply_loss(model, *_pack(chunk, pad, model.device))
        (loss * share).backward()
        loss_sum += float(loss.item()) * share
    return loss_sum
