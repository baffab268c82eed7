"""SFT and GRPO of one adapter on the distribution over a decision's lettered options.

Under constrained choice (issue 29) the prompt ends with a list of lettered options, and the
policy is the softmax of one score per option read from one forward pass (the next token's
logit of each letter, or a fixed token's logit at the end of each option's line:
:mod:`cosplay_agents.llm.options`); nothing to parse. Both updates here act on exactly that
distribution, so what is trained is what plays.

* :func:`train_choice_sft` minimises the cross-entropy ``- sum_i target_i * log p_i`` against
  a teacher's distribution over the options: one-hot for a teacher's single best action, soft
  for a distribution made from the teacher's exact values of every option.
* :func:`choice_grpo_step` needs no sampling. A group is one decision with the reward of
  *every* option known (the teacher's exact values, or each option's immediate effect), so
  the policy-gradient objective is the exact expectation ``sum_i p_i * A_i`` over the options
  instead of a sampled estimate: no importance ratio and no clipping are needed, and the KL
  to the reference (the same network with every adapter disabled) is exact over the options
  too. A fresh adapter (LoRA's ``B`` = 0) makes that KL exactly 0 before the first update.

Memory and speed: each example is one forward pass of its prompt, with the LM head run at the
last position only; a batch accumulates the gradients of its examples one pass at a time, so
the activations alive are one prompt's (no padding, and on a CPU one sequence already fills
the matmuls; see :mod:`.sft` and :mod:`.grpo_config` on the minibatch measurements). No
key/value cache of a shared prefix is used: the adapter's LoRA weights act on the prefix too,
so a prefix cached under the weights of the previous step would be stale. ``benchmarks/
choice_sft_speed.py`` measures examples per second on the embedded SmolLM2-135M.

Randomness: batches are shuffled by a ``numpy`` generator owned by the call and seeded from
the config; LoRA dropout is seeded inside ``torch.random.fork_rng``, so the caller's global
torch stream is never advanced and the same seed gives the same losses.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np

from cosplay_agents.llm.options import OptionReading, option_logits
from cosplay_agents.training.optim.adapters import AdapterModel

__all__ = [
    "ChoiceConfig",
    "ChoiceExample",
    "ChoiceGroup",
    "choice_grpo_step",
    "choice_optimizer",
    "train_choice_sft",
]

#: How far a target's entries may sum from 1 (float rounding of a softmax, not a mistake).
TARGET_SUM_TOLERANCE = 1e-6


def _token_ids(values: Iterable[Any], field: str) -> tuple[int, ...]:
    """``values`` as a tuple of ints (numpy and torch integers too; floats are refused)."""
    try:
        return tuple(operator.index(v) for v in values)
    except TypeError as err:
        raise ValueError(f"{field} must hold integer token ids: {err}") from None


def _numbers(values: Iterable[Any], field: str) -> tuple[float, ...]:
    """``values`` as a tuple of finite floats."""
    out = tuple(float(v) for v in values)
    if not all(math.isfinite(v) for v in out):
        raise ValueError(f"{field} must be finite numbers, got {out}")
    return out


@dataclass(frozen=True)
class ChoiceExample:
    """One decision: its prompt, the token of each option's label, and a target distribution.

    Sequences are stored as tuples (lists and numpy or torch integers are accepted and
    converted), so an example is hashable and cannot change after it is checked.

    Attributes:
        input_ids: the full prompt's token ids, ending right before the option letter.
        label_ids: the token whose logit is each option's score, in option order (its label
            ``A``, ``B``, ... for the letter readout).
        target: a probability distribution over the options (what SFT imitates; GRPO reads
            only the prompt and the readout).
        positions: where each option's token is read (None: all at the last token), as
            :class:`~cosplay_agents.llm.options.OptionReading` gives them.

    Raises:
        ValueError: a field is empty, ``label_ids`` (letters) or ``positions`` repeat,
            ``target`` or ``positions`` has another length than ``label_ids``, a position is
            outside the prompt, or ``target`` has a negative entry or does not sum to 1.
    """

    input_ids: tuple[int, ...]
    label_ids: tuple[int, ...]
    target: tuple[float, ...]
    positions: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        input_ids = _token_ids(self.input_ids, "ChoiceExample.input_ids")
        label_ids = _token_ids(self.label_ids, "ChoiceExample.label_ids")
        target = _numbers(self.target, "ChoiceExample.target")
        if not input_ids:
            raise ValueError("ChoiceExample.input_ids is empty: the prompt needs tokens")
        if not label_ids:
            raise ValueError("ChoiceExample.label_ids is empty: a decision needs options")
        positions = None
        if self.positions is not None:
            positions = _token_ids(self.positions, "ChoiceExample.positions")
            if len(positions) != len(label_ids):
                raise ValueError(
                    f"ChoiceExample.positions has {len(positions)} entries but label_ids has "
                    f"{len(label_ids)}: one position per option is needed"
                )
            if not all(0 <= p < len(input_ids) for p in positions):
                raise ValueError(
                    f"ChoiceExample.positions must lie in 0..{len(input_ids) - 1}, got {positions}"
                )
        if positions is None and len(set(label_ids)) != len(label_ids):
            raise ValueError(f"ChoiceExample.label_ids repeats a token: {label_ids}")
        if positions is not None and len(set(positions)) != len(positions):
            raise ValueError(f"ChoiceExample.positions repeats a position: {positions}")
        if len(target) != len(label_ids):
            raise ValueError(
                f"ChoiceExample.target has {len(target)} entries but label_ids has "
                f"{len(label_ids)}: one probability per option is needed"
            )
        if min(target) < 0 or abs(sum(target) - 1.0) > TARGET_SUM_TOLERANCE:
            raise ValueError(
                f"ChoiceExample.target must be a probability distribution (entries >= 0 "
                f"summing to 1), got {target} (sum {sum(target)})"
            )
        object.__setattr__(self, "input_ids", input_ids)
        object.__setattr__(self, "label_ids", label_ids)
        object.__setattr__(self, "target", target)
        object.__setattr__(self, "positions", positions)

    @classmethod
    def one_hot(
        cls,
        input_ids: Sequence[int],
        label_ids: Sequence[int],
        index: int,
        positions: Sequence[int] | None = None,
    ) -> ChoiceExample:
        """The example whose target is all on option ``index`` (a teacher's single pick).

        Raises:
            ValueError: ``index`` is not an option.
        """
        if not 0 <= index < len(label_ids):
            raise ValueError(f"index {index} is not one of the {len(label_ids)} options")
        target = tuple(1.0 if i == index else 0.0 for i in range(len(label_ids)))
        where = tuple(positions) if positions is not None else None
        return cls(tuple(input_ids), tuple(label_ids), target, where)

    @classmethod
    def from_reading(cls, reading: OptionReading, target: Sequence[float]) -> ChoiceExample:
        """The example of a prompt tokenised by :func:`~cosplay_agents.llm.options.read_options`."""
        return cls(reading.input_ids, reading.label_ids, tuple(target), reading.positions)


@dataclass(frozen=True)
class ChoiceGroup:
    """A GRPO group: one decision and the reward of each of its options.

    Attributes:
        example: the decision (its ``target`` is not used).
        rewards: one reward per option, in ``example.label_ids`` order.

    Raises:
        ValueError: ``rewards`` has another length than the options, or a non-finite entry.
    """

    example: ChoiceExample
    rewards: tuple[float, ...]

    def __post_init__(self) -> None:
        if not isinstance(self.example, ChoiceExample):
            raise ValueError(
                f"ChoiceGroup.example must be a ChoiceExample, not {type(self.example).__name__}"
            )
        rewards = _numbers(self.rewards, "ChoiceGroup.rewards")
        if len(rewards) != len(self.example.label_ids):
            raise ValueError(
                f"ChoiceGroup.rewards has {len(rewards)} entries but the example has "
                f"{len(self.example.label_ids)} options: one reward per option is needed"
            )
        object.__setattr__(self, "rewards", rewards)

    def advantages(self, eps: float) -> tuple[float, ...]:
        """Group-normalised rewards ``(r - mean) / (std + eps)`` (population std).

        A group whose options all have one reward has advantages of 0: it teaches nothing
        but still keeps the KL term.
        """
        r = np.asarray(self.rewards, dtype=np.float64)
        return tuple(float(a) for a in (r - r.mean()) / (r.std() + eps))


@dataclass(frozen=True)
class ChoiceConfig:
    """Settings of option-distribution SFT and GRPO.

    Attributes:
        lr: AdamW learning rate. The default is the paper's SFT cold-start rate; GRPO runs
            usually lower it (Table 4: 2e-5 to 5e-5).
        epochs: passes over the examples in :func:`train_choice_sft` (a GRPO step is one
            optimiser step whatever this is).
        batch_size: examples per optimiser step of :func:`train_choice_sft`; the gradients
            of a batch are accumulated one example per forward pass, so this changes the
            update, never the peak memory. A GRPO step takes all its groups as one batch.
        seed: seeds the shuffling and the LoRA dropout masks.
        kl_coef: weight of ``KL(p || p_ref)`` in the GRPO loss (the GRPO default of
            :class:`~cosplay_agents.training.optim.grpo_config.GRPOConfig`).
        max_grad_norm: gradient-norm clip of every optimiser step.
        std_eps: the ``eps`` of the advantages ``(r - mean) / (std + eps)``.
    """

    lr: float = 2e-4
    epochs: int = 3
    batch_size: int = 4
    seed: int = 0
    kl_coef: float = 0.05
    max_grad_norm: float = 1.0
    std_eps: float = 1e-6

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"ChoiceConfig.{name} must be a positive integer, got {value!r}")
        for name in ("lr", "max_grad_norm", "std_eps"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"ChoiceConfig.{name} must be a number > 0, got {value!r}")
        if not (isinstance(self.kl_coef, int | float) and 0 <= self.kl_coef < math.inf):
            raise ValueError(f"ChoiceConfig.kl_coef must be a number >= 0, got {self.kl_coef!r}")


def _log_probs(model: Any, example: ChoiceExample) -> Any:
    """Log-probabilities of ``example``'s options under ``model`` (float32, differentiable)."""
    import torch  # optional `local` extra (torch), loaded on use

    logits = option_logits(  # as the backend plays
        model, example.input_ids, example.label_ids, positions=example.positions
    )
    return torch.log_softmax(logits.float(), dim=-1)


def _checked(items: Iterable[Any], kind: type, field: str, caller: str) -> list[Any]:
    """``items`` as a list, refused when empty or holding anything but ``kind``."""
    out = list(items)
    if not out:
        raise ValueError(f"{caller}: {field} is empty")
    wrong = [type(x).__name__ for x in out if not isinstance(x, kind)]
    if wrong:
        raise ValueError(f"{caller}: {field} must hold {kind.__name__}s, got {wrong[0]}")
    return out


@contextmanager
def _training(model: AdapterModel, adapter: str) -> Iterator[None]:
    """Train ``adapter`` alone (dropout on) inside; restore the active adapter and mode after.

    The same model plays between updates, so it must come back in the mode it was in
    (playing with dropout on would add noise to every decision).
    """
    previous, was_training = model.active, model.peft.training
    model.activate(adapter)
    model.peft.train()
    try:
        yield
    finally:
        model.peft.train(was_training)
        model.activate(previous)


def choice_optimizer(model: AdapterModel, adapter: str, config: ChoiceConfig) -> Any:
    """An AdamW over ``adapter``'s LoRA weights, to pass to successive GRPO steps.

    Without one, each :func:`choice_grpo_step` starts a fresh AdamW, whose first update moves
    every weight by about ``lr`` in the sign of its gradient (no momentum carried over).
    """
    import torch  # optional `local` extra (torch), loaded on use

    params = list(model.parameters(adapter).values())
    return torch.optim.AdamW(params, lr=config.lr, weight_decay=0.0)


def train_choice_sft(
    model: AdapterModel,
    adapter: str,
    examples: Iterable[ChoiceExample],
    config: ChoiceConfig = ChoiceConfig(),  # noqa: B008 (frozen)
) -> list[float]:
    """Fit ``adapter``'s option distribution to the examples' targets; mean loss per step.

    Each optimiser step takes ``config.batch_size`` examples (the last batch of an epoch may
    be smaller) in an order shuffled afresh every epoch, and minimises their mean
    cross-entropy ``- sum_i target_i * log p_i``; only ``adapter``'s LoRA weights change, with
    a fresh AdamW owned by the call. The returned loss of a step is measured in the pass that
    computed its gradient (before the step's update, with dropout on).

    Raises:
        KeyError: unknown adapter.
        ValueError: no examples, or something other than :class:`ChoiceExample` in them.
        FloatingPointError: the loss became non-finite.
    """
    import torch  # optional `local` extra (torch), loaded on use

    examples = _checked(examples, ChoiceExample, "examples", "train_choice_sft")
    rng = np.random.default_rng(config.seed)
    losses: list[float] = []
    with _training(model, adapter), model.fork_rng():
        torch.manual_seed(config.seed)
        optimizer = choice_optimizer(model, adapter, config)
        for _ in range(config.epochs):
            order = rng.permutation(len(examples))
            for lo in range(0, len(order), config.batch_size):
                batch = [examples[i] for i in order[lo : lo + config.batch_size]]
                optimizer.zero_grad(set_to_none=True)
                total = 0.0
                for example in batch:
                    target = torch.tensor(example.target, device=model.device)
                    loss = -(target * _log_probs(model.peft, example)).sum()
                    (loss / len(batch)).backward()
                    total += float(loss.item())
                step_loss = total / len(batch)
                if not math.isfinite(step_loss):
                    raise FloatingPointError(f"choice SFT loss became {step_loss} on {adapter!r}")
                torch.nn.utils.clip_grad_norm_(model.trainable(), config.max_grad_norm)
                optimizer.step()
                losses.append(step_loss)
        optimizer.zero_grad(set_to_none=True)  # the gradients are the adapter's size: free them
    return losses


def choice_grpo_step(
    model: AdapterModel,
    adapter: str,
    groups: Iterable[ChoiceGroup],
    config: ChoiceConfig = ChoiceConfig(),  # noqa: B008 (frozen)
    *,
    optimizer: Any = None,
) -> dict[str, float]:
    """One GRPO update of ``adapter`` on the exact expectation over each group's options.

    Per group, with ``p`` the policy over the options, ``p_ref`` the same with every adapter
    disabled and ``A`` the group-normalised rewards (:meth:`ChoiceGroup.advantages`), the loss
    is ``- sum_i p_i A_i + kl_coef * KL(p || p_ref)``; the step minimises its mean over the
    groups with one optimiser step (gradients accumulated one group per forward pass).
    ``optimizer`` (from :func:`choice_optimizer`) carries AdamW's moments across steps;
    without one a fresh AdamW is used.

    Returns:
        The means over the groups, before the update, of ``loss``, ``kl`` (``KL(p ||
        p_ref)``), ``entropy`` (of ``p``) and ``expected_reward`` (``sum_i p_i r_i``, raw
        rewards).

    Raises:
        KeyError: unknown adapter.
        ValueError: no groups, or something other than :class:`ChoiceGroup` in them.
        FloatingPointError: the loss became non-finite.
    """
    import torch  # optional `local` extra (torch), loaded on use

    groups = _checked(groups, ChoiceGroup, "groups", "choice_grpo_step")
    totals = dict.fromkeys(("loss", "kl", "entropy", "expected_reward"), 0.0)
    with _training(model, adapter), model.fork_rng():
        torch.manual_seed(config.seed)
        optimizer = optimizer if optimizer is not None else choice_optimizer(model, adapter, config)
        model.peft.eval()  # the reference has no adapter, so no dropout; eval says so plainly
        with torch.no_grad(), model.reference() as reference:
            references = [_log_probs(reference, g.example) for g in groups]
        model.peft.train()
        optimizer.zero_grad(set_to_none=True)
        for group, log_ref in zip(groups, references, strict=True):
            log_p = _log_probs(model.peft, group.example)
            p = log_p.exp()
            advantages = torch.tensor(group.advantages(config.std_eps), device=p.device)
            rewards = torch.tensor(group.rewards, dtype=torch.float64, device=p.device)
            kl = (p * (log_p - log_ref)).sum()
            loss = -(p * advantages).sum() + config.kl_coef * kl
            (loss / len(groups)).backward()
            with torch.no_grad():
                totals["loss"] += float(loss.item())
                totals["kl"] += float(kl.item())
                totals["entropy"] += float(-(p * log_p).sum().item())
                totals["expected_reward"] += float((p.double() * rewards).sum().item())
        if not math.isfinite(totals["loss"]):
            raise FloatingPointError(f"choice GRPO loss became {totals['loss']} on {adapter!r}")
        torch.nn.utils.clip_grad_norm_(model.trainable(), config.max_grad_norm)
        optimizer.step()
        optimizer.zero_grad(set_to_none=True)
    return {name: value / len(groups) for name, value in totals.items()}
