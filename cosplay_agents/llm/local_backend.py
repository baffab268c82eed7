"""Local transformers backend: any Hugging Face causal-LM folder, named PEFT adapters per call.

This is how cosplay plays and trains with no server: the embedded SmolLM2-135M-Instruct
(:meth:`LocalBackend.embedded`) or any local folder, with one LoRA adapter per agent function
(the paper's decision and skill-bank roles) loaded side by side on one base model and switched
per call; ``adapter=None`` runs the base model through ``disable_adapter()``.

Generation applies the tokenizer's chat template and batches conversations with left padding.
Sampling is reproducible: each call draws under a forked torch RNG seeded with the call's
``seed`` (or, when none is given, the next seed of the backend's own generator), so it neither
reads nor disturbs the global torch RNG and the same seed gives the same text in any process.

Constrained choice does not generate: it scores each allowed string's log-likelihood as the
whole reply (its tokens plus the end-of-turn token) given the prompt, running all choices in
one forward pass over the prompt's key/value cache (:mod:`cosplay_agents.llm.loglik`), and
takes the best (or samples from the softmax of the scores at ``temperature > 0``). The reply
can therefore never be outside ``choices``.

Option choice (:meth:`LocalBackend.choose_option`) is cheaper still: the prompt ends with
lettered options and one forward pass scores every option, by the next token's distribution
over the letters or at the end of each option's line (:mod:`cosplay_agents.llm.options`).
A :class:`~cosplay_agents.llm.options.PrefixCache` per adapter keeps the last prompts'
key/value caches, so a game's next decision runs only the tokens after what it shares with
the previous one (the system message and instructions).

torch, transformers and peft are imported only when a backend is built.
"""

from __future__ import annotations

import asyncio
import inspect
import os
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from typing import Any

import numpy as np

from cosplay_agents.core.chat import (
    BackendError,
    ChatResult,
    Message,
    ModelNotFoundError,
    OptionChoice,
    Usage,
    UsageMeter,
    check_options,
    resolve_options,
)
from cosplay_agents.llm.embedded import ensure_embedded_model
from cosplay_agents.llm.loglik import score_batch, score_tree
from cosplay_agents.llm.options import PrefixCache, option_logits, read_options

__all__ = ["LocalBackend"]

END_OF_TURN = ("<|im_end|>", "<|eot_id|>", "<|end|>")


def _torch() -> Any:
    try:
        import torch  # optional `local` extra (torch), loaded on use
    except ImportError as exc:
        raise BackendError(
            "the local backend needs torch, transformers and peft: pip install 'cosplay[local]'"
        ) from exc
    return torch


class LocalBackend:
    """A :class:`~cosplay_agents.core.chat.ChatBackend` running a local model in-process.

    Args:
        model_path: a Hugging Face model folder (config, weights, tokenizer with a chat template).
        adapters: ``{name: folder}`` of PEFT adapters to load now (more via :meth:`load_adapter`).
        device: a torch device string.
        dtype: torch dtype name for the weights (``"float32"``, ``"bfloat16"``, ...).
        seed: seeds the backend's own generator, which supplies per-call seeds when a call
            gives none.
        max_batch: most sequences one forward pass holds (conversations x samples, or choices).
        choice_scoring: ``"sum"`` (log-probability of the whole reply) or ``"mean"`` (per token).
        threads: torch intra-op threads for the whole process (None leaves torch's setting).
        prefix_slots: prompts whose key/value cache :meth:`choose_option` keeps per adapter
            for the next call to reuse (0: none, every call runs its whole prompt).
    """

    def __init__(
        self,
        model_path: str | os.PathLike[str],
        *,
        adapters: Mapping[str, str | os.PathLike[str]] | None = None,
        device: str = "cpu",
        dtype: str = "float32",
        seed: int = 0,
        max_batch: int = 16,
        choice_scoring: str = "sum",
        threads: int | None = None,
        name: str | None = None,
        prefix_slots: int = 2,
    ) -> None:
        torch = _torch()
        from transformers import (  # optional `local` extra (torch), loaded on use
            AutoModelForCausalLM,
            AutoTokenizer,
        )

        if choice_scoring not in ("sum", "mean"):
            raise ValueError(f"choice_scoring must be 'sum' or 'mean', got {choice_scoring!r}")
        if not isinstance(getattr(torch, dtype, None), torch.dtype):
            raise ValueError(f"dtype must name a torch dtype such as 'bfloat16', got {dtype!r}")
        if isinstance(prefix_slots, bool) or not isinstance(prefix_slots, int) or prefix_slots < 0:
            raise ValueError(f"prefix_slots must be an int >= 0, got {prefix_slots!r}")
        if not os.path.isdir(model_path):
            raise ModelNotFoundError(f"no model folder at {os.fspath(model_path)!r}")
        if threads is not None:
            torch.set_num_threads(threads)
        self.name = name or f"local:{os.path.basename(os.fspath(model_path).rstrip('/'))}"
        self.meter = UsageMeter()
        self.device = device
        self.max_batch = max_batch
        self.choice_scoring = choice_scoring
        self.tokenizer = AutoTokenizer.from_pretrained(os.fspath(model_path))
        self.tokenizer.padding_side = "left"
        if self.tokenizer.pad_token_id is None:
            self.tokenizer.pad_token = self.tokenizer.eos_token
        if not self.tokenizer.chat_template:
            raise BackendError(f"the tokenizer in {os.fspath(model_path)!r} has no chat template")
        # optional `local` extra (torch), loaded on use
        from transformers.utils import logging as hf_logging

        hf_logging.disable_progress_bar()  # a per-load bar in every `cosplay bench` is noise
        self.model = AutoModelForCausalLM.from_pretrained(
            os.fspath(model_path), dtype=getattr(torch, dtype)
        ).to(device)
        self.model.eval()
        # transformers 5 renamed the forward's ``past_key_values`` to ``cache``.
        params = inspect.signature(self.model.forward).parameters
        self._cache_kw = "cache" if "cache" in params else "past_key_values"
        self._keep_logits = "logits_to_keep" in params
        self._peft = False
        self._rng = np.random.default_rng(seed)
        self._lock = threading.Lock()
        self.prefix_slots = prefix_slots
        self._prefix: dict[str | None, PrefixCache] = {}  # per adapter (None: the base model)
        vocab = self.tokenizer.get_vocab()
        ends = {self.tokenizer.eos_token_id, *(vocab[t] for t in END_OF_TURN if t in vocab)}
        self._stop_ids = sorted(i for i in ends if i is not None)
        self._end_id = next((vocab[t] for t in END_OF_TURN if t in vocab), None)
        if self._end_id is None:
            self._end_id = self.tokenizer.eos_token_id
        for adapter, path in (adapters or {}).items():
            self.load_adapter(adapter, path)

    @classmethod
    def embedded(
        cls, *, cache_dir: str | os.PathLike[str] | None = None, **kwargs: Any
    ) -> LocalBackend:
        """The embedded SmolLM2-135M-Instruct (converted into the cache on first use)."""
        kwargs.setdefault("name", "smollm2")
        return cls(ensure_embedded_model(cache_dir), **kwargs)

    @property
    def adapters(self) -> list[str]:
        """Names of the loaded adapters."""
        return sorted(self.model.peft_config) if self._peft else []

    def load_adapter(self, name: str, path: str | os.PathLike[str]) -> None:
        """Load the PEFT adapter saved in ``path`` under ``name`` (the name calls will use)."""
        from peft import PeftModel  # optional `local` extra (torch), loaded on use

        if not os.path.isdir(path):
            raise ModelNotFoundError(f"no adapter folder at {os.fspath(path)!r}")
        with self._lock:
            if name in self.adapters:
                raise ValueError(f"adapter {name!r} is already loaded")
            if not self._peft:
                self.model = PeftModel.from_pretrained(self.model, os.fspath(path), name)
                self._peft = True
            else:
                self.model.load_adapter(os.fspath(path), adapter_name=name)
            self.model.eval()

    # -- the protocol ---------------------------------------------------------------------

    def chat(self, messages: Sequence[Message], **options: Any) -> ChatResult:
        """Answer one conversation (options as in :class:`ChatBackend`)."""
        return self.chat_batch([messages], **options)[0]

    async def achat(self, messages: Sequence[Message], **options: Any) -> ChatResult:
        """Run :meth:`chat` in a worker thread; calls are serialised on the one model."""
        return await asyncio.to_thread(self.chat, messages, **options)

    def chat_batch(
        self, conversations: Sequence[Sequence[Message]], **options: Any
    ) -> list[ChatResult]:
        """Answer several conversations with the same options in left-padded batches.

        One seed covers the whole call, so a conversation's sampled text can depend on what it
        was batched with; greedy decoding (``temperature=0``) does not.
        """
        opts = resolve_options(options)
        for messages in conversations:
            check_options(messages, opts["n"], opts["temperature"], opts["top_p"],
                          opts["max_tokens"], opts["choices"])  # fmt: skip
        seed = opts["seed"] if opts["seed"] is not None else int(self._rng.integers(2**31))
        prompts = [self._prompt(m) for m in conversations]
        torch = _torch()
        start = time.perf_counter()
        with self._lock, torch.inference_mode(), self._adapter(opts["adapter"]):
            if opts["choices"] is not None:
                outs = [self._choose(p, list(opts["choices"]), opts, seed) for p in prompts]
            else:
                outs = []
                per = max(1, self.max_batch // opts["n"])
                for i in range(0, len(prompts), per):
                    outs.extend(self._generate(prompts[i : i + per], opts, seed))
        share = (time.perf_counter() - start) / max(1, len(prompts))
        results = []
        for texts, reasons, prompt_tokens, completion_tokens, chosen, scores in outs:
            usage = Usage(prompt_tokens, completion_tokens, share)
            self.meter.record(usage, opts["adapter"])
            mode = "loglik" if opts["choices"] is not None else None
            model = opts["adapter"] or self.name
            results.append(
                ChatResult(texts, usage, model, opts["adapter"], chosen, reasons, mode, scores)
            )
        return results

    def choose_option(
        self,
        messages: Sequence[Message],
        n_options: int,
        *,
        temperature: float = 0.0,
        seed: int | None = None,
        adapter: str | None = None,
        readout: str = "letter",
    ) -> OptionChoice:
        """Pick one of the ``n_options`` lettered options the conversation's last message lists.

        The prompt is the chat template with the generation prompt and nothing after it; each
        option's score is read as ``readout`` says (:data:`~cosplay_agents.llm.options.READOUTS`:
        the next token's logit of its letter, or a fixed token's logit at the end of its line),
        and the scores' softmax is the policy. ``temperature=0`` takes the most likely option;
        above 0 it samples from ``softmax(logits / temperature)`` with a generator seeded by
        ``seed`` (or, when none is given, the next seed of the backend's own generator), so
        the global torch RNG is neither read nor disturbed.
        """
        check_options(messages, 1, temperature, 1.0, 1, None)
        reading = read_options(self.tokenizer, messages, n_options, readout)
        seed = seed if seed is not None else int(self._rng.integers(2**31))
        ids = list(reading.input_ids)
        torch = _torch()
        start = time.perf_counter()
        with self._lock, torch.inference_mode(), self._adapter(adapter):
            cache = None
            if self.prefix_slots:
                cache = self._prefix.setdefault(adapter, PrefixCache(self.prefix_slots))
            logits = option_logits(
                self.model, ids, reading.label_ids, positions=reading.positions, cache=cache
            ).cpu()
            cached = cache.last_reused if cache is not None else 0
            logprobs = torch.log_softmax(logits, dim=0).tolist()
            if temperature > 0:
                probs = torch.softmax(logits / temperature, dim=0)
                gen = torch.Generator().manual_seed(seed)
                index = int(torch.multinomial(probs, 1, generator=gen)[0])
            else:
                index = int(logits.argmax())
        self.meter.record(Usage(len(ids), 0, time.perf_counter() - start), adapter)
        return OptionChoice(index, tuple(logprobs), len(ids), cached)

    def clear_prefix_cache(self) -> None:
        """Forget the prompts :meth:`choose_option` kept, and their memory.

        Weights changed in place are noticed without this; it is for timing cold calls.
        """
        with self._lock:
            self._prefix.clear()

    def close(self) -> None:
        """Drop the model so its memory can be freed."""
        with self._lock:
            self.model = None
            self._prefix.clear()

    def count_tokens(self, messages: Sequence[Message]) -> int:
        """The prompt's exact token count (chat template included), for prompt budgets."""
        return len(self.tokenizer(self._prompt(messages), add_special_tokens=False).input_ids)

    # -- internals ------------------------------------------------------------------------

    def _prompt(self, messages: Sequence[Message]) -> str:
        return self.tokenizer.apply_chat_template(
            [dict(m) for m in messages], add_generation_prompt=True, tokenize=False
        )

    @contextmanager
    def _adapter(self, name: str | None) -> Iterator[None]:
        if self.model is None:
            raise BackendError(f"{self.name} is closed")
        if name is not None and name not in self.adapters:
            raise ModelNotFoundError(
                f"{self.name} has no adapter {name!r}; loaded: {self.adapters or 'none'}"
            )
        if not self._peft:
            yield
        elif name is None:
            with self.model.disable_adapter():
                yield
        else:
            self.model.set_adapter(name)
            yield

    def _generate(
        self, prompts: list[str], opts: Mapping[str, Any], seed: int
    ) -> list[tuple[list[str], list[str], int, int, list[str | None], list[float]]]:
        from transformers import GenerationConfig  # optional `local` extra (torch), loaded on use

        torch = _torch()
        enc = self.tokenizer(prompts, return_tensors="pt", padding=True, add_special_tokens=False)
        enc = {k: v.to(self.device) for k, v in enc.items()}
        sample = opts["temperature"] > 0
        config = GenerationConfig(
            max_new_tokens=opts["max_tokens"],
            do_sample=sample,
            temperature=opts["temperature"] if sample else 1.0,
            top_p=opts["top_p"] if sample else 1.0,
            top_k=0 if sample else 50,
            num_return_sequences=opts["n"],
            pad_token_id=self.tokenizer.pad_token_id,
            eos_token_id=self._stop_ids,
        )
        criteria = []
        if opts["stop"]:
            criteria.append(self._stop_criterion(enc["input_ids"].shape[1], opts["stop"]))
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            out = self.model.generate(
                **enc, generation_config=config, stopping_criteria=criteria or None
            )
        new = out[:, enc["input_ids"].shape[1] :].tolist()
        lengths = enc["attention_mask"].sum(dim=1).tolist()
        results = []
        for i, prompt_len in enumerate(lengths):
            texts, reasons, used = [], [], 0
            for row in new[i * opts["n"] : (i + 1) * opts["n"]]:
                cut = next((j for j, t in enumerate(row) if t in self._stop_ids), None)
                tokens = row if cut is None else row[:cut]
                used += len(tokens) + (cut is not None)
                text = self.tokenizer.decode(tokens, skip_special_tokens=True)
                reason = "length" if cut is None else "stop"
                for s in opts["stop"] or ():
                    if s in text:
                        text, reason = text[: text.index(s)], "stop"
                texts.append(text)
                reasons.append(reason)
            results.append((texts, reasons, int(prompt_len), used, [], []))
        return results

    def _stop_criterion(self, prompt_width: int, stops: Sequence[str]) -> Any:
        """Stop a row once its *generated* text contains a stop string.

        transformers' own ``stop_strings`` also match across the prompt boundary (a prompt
        ending in a newline plus one generated newline "contains" a blank line), which would
        end a reply before it produced the stop string at all.
        """
        from transformers import StoppingCriteria  # optional `local` extra (torch), loaded on use

        tokenizer = self.tokenizer

        class StopOnStrings(StoppingCriteria):
            def __call__(self, input_ids: Any, scores: Any, **kwargs: Any) -> Any:
                torch = _torch()
                rows = tokenizer.batch_decode(input_ids[:, prompt_width:], skip_special_tokens=True)
                done = [any(s in text for s in stops) for text in rows]
                return torch.tensor(done, dtype=torch.bool, device=input_ids.device)

        return StopOnStrings()

    def _choose(
        self, prompt: str, choices: list[str], opts: Mapping[str, Any], seed: int
    ) -> tuple[list[str], list[str], int, int, list[str | None], list[float]]:
        """Score every choice as the complete reply; pick the best or sample by the scores."""
        torch = _torch()
        ids = self.tokenizer(prompt, add_special_tokens=False)["input_ids"]
        prompt_ids = torch.tensor([ids], device=self.device)
        # Only the last position's logits are needed: a full (prompt x vocab) logits tensor
        # would cost a fifth of a small model's prefill and hundreds of MB for a long prompt.
        keep = {"logits_to_keep": 1} if self._keep_logits else {}
        out = self.model(input_ids=prompt_ids, use_cache=True, **keep)
        first = torch.log_softmax(out.logits[0, -1].float(), dim=-1)
        cache = getattr(out, "cache", None)
        if cache is None:
            cache = out.past_key_values
        tails = [
            self.tokenizer(c, add_special_tokens=False)["input_ids"] + [self._end_id]
            for c in choices
        ]
        if getattr(cache, "is_croppable", False):
            # All choices in one pass over the one prompt cache, cropped back afterwards.
            raw = score_tree(self.model, cache, first, tails, len(ids), self._cache_kw)
        else:
            raw = score_batch(
                self.model, cache, first, tails, len(ids), self._cache_kw,
                self.tokenizer.pad_token_id, max_batch=self.max_batch,
            )  # fmt: skip
        if self.choice_scoring == "mean":
            raw = [v / len(t) for v, t in zip(raw, tails, strict=True)]
        scores = [float(v) for v in raw]
        values = torch.tensor(scores)
        if opts["temperature"] > 0:
            gen = torch.Generator().manual_seed(seed)
            probs = torch.softmax(values / opts["temperature"], dim=0)
            picks = torch.multinomial(probs, opts["n"], replacement=True, generator=gen).tolist()
        else:
            picks = [int(values.argmax())] * opts["n"]
        texts = [choices[p] for p in picks]
        scored = sum(len(t) for t in tails)
        return texts, ["stop"] * opts["n"], len(ids), scored, list(texts), scores
