"""A tiny random Llama saved to a folder offline, for the local-backend tests.

The local and option-choice tests each need a real model folder (a base, a tokenizer, LoRA
adapters) that ``LocalBackend`` loads as it would a downloaded one; nothing may download, so
the tokenizer is trained on the test's own corpus. Each test keeps its own sizes (its exact
expected values depend on them) and passes them in.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

#: A ChatML template (SmolLM2's shape), so prompts look like the embedded model's.
CHATML = (
    "{% for m in messages %}<|im_start|>{{ m['role'] }}\n{{ m['content'] }}<|im_end|>\n"
    "{% endfor %}{% if add_generation_prompt %}<|im_start|>assistant\n{% endif %}"
)
SPECIAL_TOKENS = ["<|endoftext|>", "<|im_start|>", "<|im_end|>"]


def chatml_tokenizer(
    corpus: list[str],
    vocab_size: int,
    *,
    byte_alphabet: bool = False,
    doubled_letter: str | None = None,
) -> Any:
    """A byte-level BPE trained on ``corpus`` with ChatML specials, as a transformers tokenizer.

    ``byte_alphabet`` starts from all 256 bytes (any text encodes); without it only the
    corpus's bytes are tokens, so every token decodes to whole characters. ``doubled_letter``
    becomes two tokens after training: the corpus never had it doubled, so no merge joins it.
    """
    from tokenizers import Tokenizer, decoders, models, normalizers, pre_tokenizers, trainers
    from transformers import PreTrainedTokenizerFast

    raw = Tokenizer(models.BPE())
    raw.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    alphabet = pre_tokenizers.ByteLevel.alphabet() if byte_alphabet else []
    trainer = trainers.BpeTrainer(
        vocab_size=vocab_size, special_tokens=SPECIAL_TOKENS, initial_alphabet=alphabet
    )
    raw.train_from_iterator(corpus, trainer)
    raw.decoder = decoders.ByteLevel()
    if doubled_letter is not None:
        raw.normalizer = normalizers.Replace(doubled_letter, doubled_letter * 2)
    return PreTrainedTokenizerFast(
        tokenizer_object=raw, eos_token="<|im_end|>", pad_token="<|endoftext|>",
        bos_token=None, chat_template=CHATML,
    )  # fmt: skip


def save_tiny_llama(folder: Path, tokenizer: Any, max_positions: int) -> Path:
    """A 2-layer, 32-wide random Llama (seed 0) and ``tokenizer``, saved in ``folder / "base"``."""
    import torch
    from transformers import LlamaConfig, LlamaForCausalLM

    torch.manual_seed(0)
    config = LlamaConfig(
        vocab_size=len(tokenizer), hidden_size=32, intermediate_size=64, num_hidden_layers=2,
        num_attention_heads=4, num_key_value_heads=2, max_position_embeddings=max_positions,
        tie_word_embeddings=True, eos_token_id=tokenizer.eos_token_id,
        pad_token_id=tokenizer.pad_token_id, bos_token_id=None,
    )  # fmt: skip
    base = folder / "base"
    LlamaForCausalLM(config).save_pretrained(base)
    tokenizer.save_pretrained(base)
    return base


def save_lora(base: Path, folder: Path, seed: int, target_modules: list[str]) -> Path:
    """A rank-4 LoRA adapter on ``base`` with random (not zero) weights, saved in ``folder``.

    ``init_lora_weights=False`` so the adapter changes the outputs from the first call.
    """
    import torch
    from peft import LoraConfig, get_peft_model
    from transformers import LlamaForCausalLM

    torch.manual_seed(seed)
    lora = LoraConfig(r=4, lora_alpha=16, target_modules=target_modules, init_lora_weights=False)
    get_peft_model(LlamaForCausalLM.from_pretrained(base), lora).save_pretrained(folder)
    return folder
