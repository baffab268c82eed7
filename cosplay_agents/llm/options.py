"""Constrained choice among lettered options: one forward pass, one score per option.

The local LLM decides by reading a prompt that ends with a list of options labelled ``A``,
``B``, ... and scoring every option from that one forward pass (the policy is the scores'
softmax). Nothing can fail to parse, and supervised and reinforcement training act on exactly
the numbers play samples from. Two readouts (:data:`READOUTS`) say where the scores are read:

* ``"letter"``, multiple-choice style: the next-token logits after the whole list,
  **restricted to the option labels**. To pick, the model must compare every option at one
  position.
* ``"line"``: at the last token of each option's line, the logit of one fixed token
  (:data:`LINE_SCORE_TEXT`). An option's score is computed where its own numbers are (from
  the state and the lines above it), so what is learned is a function of one option's effect,
  as a non-LLM learner over the printed effects learns it; issue 29 measured the letter
  readout at chance on Tetris after thousands of examples.

* :data:`OPTION_LABELS` are the labels in order; :func:`label_token_ids` finds the single token
  each is when it follows the prompt (a label that is two tokens would make "the next token"
  the wrong question, so it is an error).
* :func:`read_options` tokenises a prompt for a readout (the token ids, the token read for
  each option and where); :func:`option_logits` returns the scores, differentiable when grad
  is on.
* :class:`PrefixCache` keeps the key/value cache of the last prompt(s), so the next call only
  runs the tokens after the prefix they share: consecutive decisions of one game repeat the
  system message and the instructions, often most of the prompt.

torch is imported inside the functions: importing cosplay_agents.llm must stay cheap where the
``local`` extra is not installed.
"""

from __future__ import annotations

import functools
import inspect
import string
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = [
    "LINE_SCORE_TEXT",
    "OPTION_LABELS",
    "READOUTS",
    "OptionReading",
    "PrefixCache",
    "label_token_ids",
    "option_logits",
    "read_options",
]

#: Where an option's score is read (module docstring): after the list, or at its line's end.
READOUTS: tuple[str, ...] = ("letter", "line")

#: The ``"line"`` readout's token: its logit after an option's line is that option's score.
#: Any fixed token would do (an adapter learns to move it); the newline is one token in every
#: tokenizer that can print the options' list, the tiny test tokenizer's too.
LINE_SCORE_TEXT = "\n"

#: Option labels in order: "A".."Z", then "a".."z" (52 options at most).
OPTION_LABELS: tuple[str, ...] = tuple(string.ascii_uppercase + string.ascii_lowercase)

#: What a chat template's generation prompt ends with (ChatML's ``<|im_start|>assistant\n``,
#: Llama 3's header and its blank line): a label is tokenized as it appears after it, since a
#: BPE may merge a label with what precedes it differently than it tokenizes the label alone.
_LABEL_CONTEXT = "\n"


def label_token_ids(tokenizer: Any, n: int) -> list[int]:
    """The token id of each of the first ``n`` labels, as it appears right after the prompt.

    Raises:
        ValueError: ``n`` is not in ``1..len(OPTION_LABELS)``, or a label is not exactly one
            token after a newline (or is not a token that decodes back to the label).
    """
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= len(OPTION_LABELS):
        raise ValueError(f"n must be an int in 1..{len(OPTION_LABELS)} (the labels), got {n!r}")
    before = tokenizer(_LABEL_CONTEXT, add_special_tokens=False)["input_ids"]
    ids = []
    for label in OPTION_LABELS[:n]:
        tokens = tokenizer(_LABEL_CONTEXT + label, add_special_tokens=False)["input_ids"]
        added = tokens[len(before) :]
        if tokens[: len(before)] != before or len(added) != 1:
            raise ValueError(
                f"option label {label!r} is {len(added)} tokens {added} after a newline with "
                "this tokenizer, not one; the option distribution needs one token per label"
            )
        if tokenizer.decode(added).strip() != label:
            raise ValueError(
                f"option label {label!r} tokenizes to {added}, which decodes to "
                f"{tokenizer.decode(added)!r} (an unknown-token id?), not the label"
            )
        ids.append(added[0])
    return ids


@dataclass(frozen=True)
class OptionReading:
    """A prompt tokenised for scoring its options: what runs and what is read where.

    Attributes:
        input_ids: the prompt's token ids (the chat template's text, generation prompt
            included, no extra special tokens).
        label_ids: the token whose logit is each option's score.
        positions: the token index each score is read at, per option; None reads every
            score at the last token (the ``"letter"`` readout).
    """

    input_ids: tuple[int, ...]
    label_ids: tuple[int, ...]
    positions: tuple[int, ...] | None


def read_options(
    tokenizer: Any, messages: Sequence[Mapping[str, str]], n_options: int, readout: str
) -> OptionReading:
    """Tokenise ``messages`` (the last one's last ``n_options`` lines are the options).

    The one place a prompt becomes token ids for a choice, so the backend that plays and the
    trainers that train read the same tokens at the same positions.

    Raises:
        ValueError: an unknown ``readout``, a label or :data:`LINE_SCORE_TEXT` that is not one
            token, or a last message with fewer than ``n_options`` lines.
    """
    if readout not in READOUTS:
        raise ValueError(f"readout must be one of {list(READOUTS)}, got {readout!r}")
    text = tokenizer.apply_chat_template(
        [dict(m) for m in messages], add_generation_prompt=True, tokenize=False
    )
    if readout == "letter":
        ids = tokenizer(text, add_special_tokens=False)["input_ids"]
        return OptionReading(tuple(ids), tuple(label_token_ids(tokenizer, n_options)), None)
    label_token_ids(tokenizer, n_options)  # the same bounds on n_options
    score = tokenizer(LINE_SCORE_TEXT, add_special_tokens=False)["input_ids"]
    if len(score) != 1:
        raise ValueError(f"LINE_SCORE_TEXT {LINE_SCORE_TEXT!r} is {len(score)} tokens, not one")
    content = str(messages[-1]["content"])
    lines = content.split("\n")
    if len(lines) < n_options:
        raise ValueError(
            f"the last message has {len(lines)} lines, fewer than the {n_options} options"
        )
    start = text.rfind(content)
    if start < 0:
        raise ValueError("the chat template does not reproduce the last message's content")
    # Each option line's last character, in the rendered text.
    ends, offset = [], start
    for k, line in enumerate(lines):
        offset += len(line)
        if k >= len(lines) - n_options:
            ends.append(offset - 1)
        offset += 1  # the newline
    encoded = tokenizer(text, add_special_tokens=False, return_offsets_mapping=True)
    spans = encoded["offset_mapping"]
    positions, t = [], 0
    for end in ends:
        while t < len(spans) and spans[t][1] <= end:
            t += 1
        if t == len(spans) or spans[t][0] > end:
            raise ValueError(f"no token covers character {end} of the prompt (an option's end)")
        positions.append(t)
    return OptionReading(tuple(encoded["input_ids"]), tuple(score) * n_options, tuple(positions))


def option_logits(
    model: Any,
    input_ids: Sequence[int] | Any,
    label_ids: Sequence[int] | Any,
    *,
    positions: Sequence[int] | None = None,
    cache: PrefixCache | None = None,
) -> Any:
    """Each option's score: the logit of ``label_ids[k]`` at ``positions[k]``.

    Args:
        model: a causal LM (transformers, or a PEFT model wrapping one); its active adapter is
            the one used.
        input_ids: the whole prompt's token ids, 1-D (list or tensor).
        label_ids: the token read for each option (:func:`read_options`).
        positions: where each option's token is read; None: all at the last token (the
            next-token logits restricted to ``label_ids``).
        cache: a :class:`PrefixCache` to reuse the prompt's shared prefix from earlier calls;
            only without grad (the cached prefix is a constant, its gradient would be lost).

    Returns:
        A float32 tensor of shape ``[len(label_ids)]``, differentiable when grad is on.
    """
    import torch  # optional `local` extra (torch), loaded on use

    ids = input_ids.tolist() if isinstance(input_ids, torch.Tensor) else list(input_ids)
    if not ids or not all(isinstance(t, int) for t in ids):
        raise ValueError("input_ids must be a non-empty 1-D sequence of token ids")
    device = next(model.parameters()).device
    labels = torch.as_tensor(label_ids, dtype=torch.long, device=device)
    if labels.ndim != 1 or labels.numel() == 0:
        raise ValueError("label_ids must be a non-empty 1-D sequence of token ids")
    where = [len(ids) - 1] * labels.numel() if positions is None else [int(p) for p in positions]
    if len(where) != labels.numel() or not all(0 <= p < len(ids) for p in where):
        raise ValueError(
            f"positions must give one index in 0..{len(ids) - 1} per label, got {positions!r}"
        )
    first = min(where)
    if cache is not None:
        rows = cache.logits_from(model, ids, first)
    else:
        keep = {"logits_to_keep": len(ids) - first} if _forward_keywords(model)[1] else {}
        out = model(input_ids=torch.tensor([ids], device=device), use_cache=False, **keep)
        rows = out.logits[0, -(len(ids) - first) :]
    at = torch.as_tensor([p - first for p in where], dtype=torch.long, device=device)
    return rows[at, labels].float()


def _forward_keywords(model: Any) -> tuple[str, bool]:
    """The forward's name for the KV cache and whether it takes ``logits_to_keep``.

    transformers 5 renamed ``past_key_values`` to ``cache``. A PEFT model's forward takes
    ``**kwargs`` and hands them to the base model, whose signature is the one that counts.
    """
    base = model.get_base_model() if hasattr(model, "get_base_model") else model
    return _signature_keywords(type(base))


@functools.cache
def _signature_keywords(model_type: type) -> tuple[str, bool]:
    params = inspect.signature(model_type.forward).parameters
    return ("cache" if "cache" in params else "past_key_values"), "logits_to_keep" in params


@dataclass
class _Entry:
    """One cached prompt: its ids, their key/value cache and the weights it was computed with."""

    ids: list[int]
    kv: Any
    stamp: tuple[tuple[int, int], ...]


class PrefixCache:
    """The key/value cache of the last prompt(s), reused for the prefix the next one shares.

    Each call runs only the tokens after the longest prefix the new prompt shares with a kept
    prompt: that entry's cache is cropped back to the shared prefix (in place, no copy), the
    rest of the prompt is run over it, and the entry then holds the new prompt. So decisions
    of one game, which repeat the system message and instructions, pay for those once.

    Memory is bounded: at most ``slots`` prompts are kept (least recently used dropped first);
    a prompt sharing fewer than ``min_shared`` tokens with every entry starts a fresh one
    (that little is cheaper to recompute than an entry of another conversation is to lose).

    One cache belongs to one model and one adapter: the keys and values depend on both.
    Weights that change in place (an optimiser step, ``load_state_dict``) are noticed through
    the parameters' version counters and the stale entries dropped; switching adapters is
    not, so keep one cache per adapter (as :class:`~cosplay_agents.llm.LocalBackend` does).
    Use it without grad only (:func:`option_logits` refuses otherwise).

    Attributes:
        last_reused: prompt tokens the last call took from the cache.
        reused_tokens, computed_tokens: totals over all calls, taken from the cache and run.
    """

    def __init__(self, slots: int = 1, *, min_shared: int = 16) -> None:
        if isinstance(slots, bool) or not isinstance(slots, int) or slots < 1:
            raise ValueError(f"slots must be a positive int, got {slots!r}")
        self.slots = slots
        self.min_shared = min_shared
        self._entries: list[_Entry] = []  # least recently used first
        self.last_reused = 0
        self.reused_tokens = 0
        self.computed_tokens = 0

    def __len__(self) -> int:
        """Prompts kept now."""
        return len(self._entries)

    def clear(self) -> None:
        """Drop every kept prompt (their memory too)."""
        self._entries.clear()

    def logits_from(self, model: Any, ids: list[int], start: int) -> Any:
        """The logits at positions ``start..`` of ``ids``, reusing and then updating the cache.

        Only the prefix before ``start`` can come from the cache: the positions read must run.
        """
        import torch  # optional `local` extra (torch), loaded on use

        if torch.is_grad_enabled():
            raise ValueError(
                "PrefixCache works without grad only (torch.no_grad or inference_mode): a "
                "cached prefix is a constant, so its share of the gradient would be lost"
            )
        stamp = _weights_stamp(model)
        self._entries = [e for e in self._entries if e.stamp == stamp]
        entry, shared = self._best(ids)
        # At least the positions read must run: their outputs are the logits asked for.
        reuse = min(shared, start)
        if entry is not None and reuse >= self.min_shared:
            self._entries.remove(entry)
            extra = entry.kv.get_seq_length() - reuse
            if extra > 0:  # a negative crop removes that many tokens, in every version
                entry.kv.crop(-extra)
            kv = entry.kv
        else:
            reuse, kv = 0, None
            if len(self._entries) >= self.slots:
                self._entries.pop(0)
        cache_kw, keep = _forward_keywords(model)
        device = next(model.parameters()).device
        out = model(
            input_ids=torch.tensor([ids[reuse:]], device=device),
            use_cache=True,
            **({cache_kw: kv} if kv is not None else {}),
            **({"logits_to_keep": len(ids) - start} if keep else {}),
        )
        if kv is None:
            kv = getattr(out, "cache", None)
            if kv is None:
                kv = out.past_key_values
        if getattr(kv, "is_croppable", False) and kv.get_seq_length() == len(ids):
            self._entries.append(_Entry(list(ids), kv, stamp))
        self.last_reused = reuse
        self.reused_tokens += reuse
        self.computed_tokens += len(ids) - reuse
        return out.logits[0, -(len(ids) - start) :]

    def _best(self, ids: list[int]) -> tuple[_Entry | None, int]:
        """The kept prompt sharing the longest prefix with ``ids``, and that length."""
        best, best_len = None, 0
        for entry in self._entries:
            shared = _shared_prefix(entry.ids, ids)
            if shared > best_len:
                best, best_len = entry, shared
        return best, best_len


def _shared_prefix(a: list[int], b: list[int]) -> int:
    """Length of the longest common prefix of two id lists."""
    n = min(len(a), len(b))
    if a[:n] == b[:n]:
        return n
    lo, hi = 0, n  # a[:lo] == b[:lo] and a[:hi] != b[:hi]: bisect on slice equality (C speed)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if a[:mid] == b[:mid]:
            lo = mid
        else:
            hi = mid
    return lo


def _weights_stamp(model: Any) -> tuple[tuple[int, int], ...]:
    """Where each parameter lives and how often it was changed in place.

    An optimiser step or ``load_state_dict`` bumps a parameter's version counter; moving or
    replacing weights changes their storage. Either makes cached keys and values stale.
    """
    return tuple((p.data_ptr(), p._version) for p in model.parameters())
