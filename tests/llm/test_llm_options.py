"""Option choice: the next-token distribution over option letters, the prefix cache, the backend."""

import time

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("transformers")
pytest.importorskip("peft")

from tiny_llama import chatml_tokenizer, save_lora, save_tiny_llama  # noqa: E402

from cosplay_agents.llm.local_backend import LocalBackend  # noqa: E402
from cosplay_agents.llm.options import (  # noqa: E402
    LINE_SCORE_TEXT,
    OPTION_LABELS,
    PrefixCache,
    label_token_ids,
    option_logits,
    read_options,
)

pytestmark = pytest.mark.local

SYSTEM = (
    "You play Tetris. Each turn you see the board and a list of placements, one per letter. "
    "Clear lines, avoid new holes and keep the stack low. Answer with the letter only."
)


def _options(seed: int) -> str:
    lines = [f"{label}: lines {(seed + i) % 3}, new holes {i % 2}, height {5 + seed + i}"
             for i, label in enumerate("ABCD")]  # fmt: skip
    return f"Board {seed}: the stack is {3 + seed} rows high.\n" + "\n".join(lines) + "\nWhich?"


def _messages(seed: int) -> list[dict[str, str]]:
    return [{"role": "system", "content": SYSTEM}, {"role": "user", "content": _options(seed)}]


def _line_messages(seed: int) -> list[dict[str, str]]:
    """A prompt whose last lines are its options, as ``decision.options`` builds them."""
    return [
        {"role": "system", "content": SYSTEM},
        {"role": "user", "content": _options(seed).removesuffix("\nWhich?")},
    ]


CORPUS = [SYSTEM] * 4 + [_options(s) for s in range(20)]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A tiny random Llama with a trained tokenizer and one LoRA adapter, saved offline."""
    folder = tmp_path_factory.mktemp("tiny_options")
    base = save_tiny_llama(folder, chatml_tokenizer(CORPUS, 600, byte_alphabet=True), 512)
    return base, save_lora(base, folder / "act", seed=1, target_modules=["q_proj", "v_proj"])


@pytest.fixture(scope="module")
def backend(tiny):
    return LocalBackend(tiny[0], adapters={"act": tiny[1]}, seed=0)


def _prompt_ids(backend, messages):
    text = backend.tokenizer.apply_chat_template(
        messages, add_generation_prompt=True, tokenize=False
    )
    return backend.tokenizer(text, add_special_tokens=False)["input_ids"]


def _plain_logits(model, ids, labels):
    """The last position's logits of one ordinary forward pass, at the labels."""
    return model(input_ids=torch.tensor([ids])).logits[0, -1, labels].float()


def test_labels_are_single_tokens_after_the_prompt(backend):
    assert OPTION_LABELS[:3] == ("A", "B", "C") and OPTION_LABELS[26] == "a"
    assert len(OPTION_LABELS) == 52
    ids = label_token_ids(backend.tokenizer, 52)
    assert len(set(ids)) == 52
    assert [backend.tokenizer.decode([i]) for i in ids] == list(OPTION_LABELS)
    # Exactly the token that follows the generation prompt when the reply is the letter.
    prompt = backend.tokenizer.apply_chat_template(
        _messages(0), add_generation_prompt=True, tokenize=False
    )
    with_reply = backend.tokenizer(prompt + "D", add_special_tokens=False)["input_ids"]
    assert with_reply == _prompt_ids(backend, _messages(0)) + [ids[3]]


def test_label_token_ids_refuses_bad_counts_and_two_token_labels(backend):
    for bad in (0, -1, 53, True):
        with pytest.raises(ValueError, match=r"n must be an int in 1\.\.52"):
            label_token_ids(backend.tokenizer, bad)
    split = chatml_tokenizer(CORPUS, 600, byte_alphabet=True, doubled_letter="C")
    assert label_token_ids(split, 2) == label_token_ids(backend.tokenizer, 2)
    with pytest.raises(ValueError, match="option label 'C' is 2 tokens"):
        label_token_ids(split, 3)


def test_option_logits_equal_a_plain_forward(backend):
    model = backend.model
    labels = label_token_ids(backend.tokenizer, 4)
    ids = _prompt_ids(backend, _messages(1))
    with torch.no_grad(), model.disable_adapter():
        expected = _plain_logits(model, ids, labels)
        got = option_logits(model, ids, labels)
        from_tensor = option_logits(model, torch.tensor(ids), torch.tensor(labels))
    assert got.shape == (4,) and got.dtype == torch.float32
    assert torch.allclose(got, expected, atol=1e-5)
    assert torch.equal(got, from_tensor)
    with pytest.raises(ValueError, match="input_ids"):
        option_logits(model, [], labels)


def test_option_logits_are_differentiable(backend):
    model = backend.model
    model.set_adapter("act")
    labels = label_token_ids(backend.tokenizer, 4)
    lora = [p for n, p in model.named_parameters() if "lora_" in n]
    for p in lora:
        p.requires_grad_(True)
    try:
        logits = option_logits(model, _prompt_ids(backend, _messages(2)), labels)
        torch.log_softmax(logits, dim=0)[0].backward()
        assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in lora)
    finally:
        for p in lora:
            p.grad = None
            p.requires_grad_(False)


def test_prefix_cache_gives_the_same_values_and_reuses_the_shared_prefix(backend):
    model = backend.model
    labels = label_token_ids(backend.tokenizer, 4)
    prompts = [_prompt_ids(backend, _messages(s)) for s in (3, 4, 5)]
    shared = next(i for i, (a, b) in enumerate(zip(*prompts[:2], strict=False)) if a != b)
    assert shared > 30  # the system message and the user turn's opening
    cache = PrefixCache()
    with torch.inference_mode(), model.disable_adapter():
        for k, ids in enumerate(prompts):
            plain = option_logits(model, ids, labels)
            cached = option_logits(model, ids, labels, cache=cache)
            assert torch.allclose(cached, plain, atol=1e-4)
            assert cache.last_reused == (0 if k == 0 else shared)
        again = option_logits(model, prompts[2], labels, cache=cache)  # the same prompt twice
        assert cache.last_reused == len(prompts[2]) - 1  # the last token must still run
        assert torch.allclose(again, plain, atol=1e-4)
    assert len(cache) == 1  # one slot: memory stays bounded
    assert cache.reused_tokens == 2 * shared + len(prompts[2]) - 1
    assert cache.computed_tokens == sum(map(len, prompts)) + len(prompts[2]) - cache.reused_tokens


def test_prefix_cache_slots_keep_two_conversations_apart(backend):
    model = backend.model
    labels = label_token_ids(backend.tokenizer, 4)
    other = [{"role": "system", "content": "Pick a skill for 2048 by its letter."},
             {"role": "user", "content": _options(7)}]  # fmt: skip
    calls = [_messages(3), other, _messages(4), other]
    cache = PrefixCache(slots=2)
    reused = []
    with torch.inference_mode(), model.disable_adapter():
        for messages in calls:
            ids = _prompt_ids(backend, messages)
            got = option_logits(model, ids, labels, cache=cache)
            assert torch.allclose(got, option_logits(model, ids, labels), atol=1e-4)
            reused.append(cache.last_reused)
    assert reused[:2] == [0, 0] and reused[2] > 30 and reused[3] == len(ids) - 1
    assert len(cache) == 2


def test_prefix_cache_drops_entries_when_weights_change_and_refuses_grad(backend):
    model = backend.model
    labels = label_token_ids(backend.tokenizer, 4)
    ids = _prompt_ids(backend, _messages(3))
    cache = PrefixCache()
    weight = model.get_base_model().model.layers[0].self_attn.k_proj.weight
    with torch.no_grad(), model.disable_adapter():
        option_logits(model, ids, labels, cache=cache)
        saved = weight.clone()
        try:
            weight.mul_(1.5)  # what an optimiser step does: in place
            got = option_logits(model, ids, labels, cache=cache)
            assert cache.last_reused == 0
            assert torch.allclose(got, option_logits(model, ids, labels), atol=1e-4)
        finally:
            weight.copy_(saved)
    with pytest.raises(ValueError, match="without grad"):
        option_logits(model, ids, labels, cache=cache)


def test_choose_option_greedy_is_the_argmax_of_the_plain_forward(backend):
    messages = _messages(6)
    ids = _prompt_ids(backend, messages)
    labels = label_token_ids(backend.tokenizer, 4)
    backend.meter.drain()
    for adapter in (None, "act", None):
        picked = backend.choose_option(messages, 4, adapter=adapter)
        model = backend.model
        with torch.no_grad():
            if adapter is None:
                with model.disable_adapter():
                    expected = torch.log_softmax(_plain_logits(model, ids, labels), 0)
            else:
                model.set_adapter(adapter)
                expected = torch.log_softmax(_plain_logits(model, ids, labels), 0)
        assert picked.logprobs == pytest.approx(expected.tolist(), abs=1e-4)
        assert picked.index == int(expected.argmax())
        assert picked.prompt_tokens == len(ids)
    assert picked.cached_tokens == len(ids) - 1  # the base model's cache, kept across "act"
    usage = backend.meter.drain()
    assert usage["prompt_tokens"] == 3 * len(ids) and usage["calls"] == 3
    assert usage["completion_tokens"] == 0
    assert set(usage["by_adapter"]) == {"act", "base"}


def test_choose_option_sampling_is_seeded_and_leaves_the_global_rng(backend, tiny):
    messages = _messages(8)
    state = torch.get_rng_state()
    draws = [backend.choose_option(messages, 4, temperature=50.0, seed=s).index
             for s in range(24)]  # fmt: skip
    again = [backend.choose_option(messages, 4, temperature=50.0, seed=s).index
             for s in range(24)]  # fmt: skip
    assert draws == again and len(set(draws)) > 1
    assert torch.equal(state, torch.get_rng_state())
    # Without a seed, the backend's own generator (seed=0) supplies them: reproducible.
    fresh = [LocalBackend(tiny[0], seed=0, prefix_slots=0) for _ in range(2)]
    runs = [[f.choose_option(messages, 4, temperature=50.0).index for _ in range(12)]
            for f in fresh]  # fmt: skip
    assert runs[0] == runs[1]
    assert fresh[0].choose_option(messages, 4).cached_tokens == 0  # no prefix cache
    with pytest.raises(ValueError, match="temperature"):
        backend.choose_option(messages, 4, temperature=-1.0)
    with pytest.raises(ValueError, match="n must be"):
        backend.choose_option(messages, 60)


def test_bfloat16_backend_gives_close_logprobs(tiny):
    half = LocalBackend(tiny[0], dtype="bfloat16", prefix_slots=0)
    full = LocalBackend(tiny[0], prefix_slots=0)
    assert half.model.dtype == torch.bfloat16
    for seed in range(4):
        a = full.choose_option(_messages(seed), 4)
        b = half.choose_option(_messages(seed), 4)
        assert a.logprobs == pytest.approx(b.logprobs, abs=0.05)
    with pytest.raises(ValueError, match="dtype"):
        LocalBackend(tiny[0], dtype="fp16")


@pytest.mark.slow
def test_embedded_smollm2_chooses_and_caches():
    from cosplay_agents.llm.embedded import ensure_embedded_model

    backend = LocalBackend(ensure_embedded_model(), name="smollm2")
    question = [
        {"role": "system", "content": "Answer with the letter of the right option only."},
        {"role": "user", "content": "The capital of France?\nA: London\nB: Paris\nC: Berlin"},
    ]
    start = time.perf_counter()
    first = backend.choose_option(question, 3)
    second = backend.choose_option(question, 3)
    assert time.perf_counter() - start < 30
    assert first.index == second.index == 1
    assert second.cached_tokens == second.prompt_tokens - 1
    assert second.logprobs == pytest.approx(first.logprobs, abs=1e-3)
    backend.close()
    half = LocalBackend(ensure_embedded_model(), dtype="bfloat16", prefix_slots=0)
    assert half.choose_option(question, 3).index == 1  # bfloat16 picks what float32 picks
    half.close()


def test_line_readout_reads_the_score_token_at_each_option_lines_end(backend):
    tok = backend.tokenizer
    messages = _line_messages(2)
    reading = read_options(tok, messages, 4, "line")
    lines = messages[-1]["content"].split("\n")[-4:]
    for line, position in zip(lines, reading.positions, strict=True):
        assert tok.decode(list(reading.input_ids[: position + 1])).endswith(line)
        assert not tok.decode(list(reading.input_ids[:position])).endswith(line)
    newline = tok(LINE_SCORE_TEXT, add_special_tokens=False)["input_ids"]
    assert reading.label_ids == tuple(newline) * 4
    assert list(reading.input_ids) == _prompt_ids(backend, messages)  # the text that plays
    letter = read_options(tok, messages, 4, "letter")
    assert letter.positions is None and letter.input_ids == reading.input_ids
    assert list(letter.label_ids) == label_token_ids(tok, 4)
    with pytest.raises(ValueError, match="readout must be one of"):
        read_options(tok, messages, 4, "column")
    with pytest.raises(ValueError, match="fewer than the 9 options"):
        read_options(tok, [{"role": "user", "content": "A: 1\nB: 2"}], 9, "line")


def test_line_scores_equal_a_plain_forward_with_and_without_the_cache(backend):
    model = backend.model
    readings = [read_options(backend.tokenizer, _line_messages(s), 4, "line") for s in (3, 4, 4)]
    cache = PrefixCache()
    with torch.inference_mode(), model.disable_adapter():
        for k, reading in enumerate(readings):
            ids, labels, where = list(reading.input_ids), reading.label_ids, reading.positions
            full = model(input_ids=torch.tensor([ids])).logits[0]
            plain = full[list(where), list(labels)].float()
            assert torch.allclose(option_logits(model, ids, labels, positions=where), plain,
                                  atol=1e-4)  # fmt: skip
            cached = option_logits(model, ids, labels, positions=where, cache=cache)
            assert torch.allclose(cached, plain, atol=1e-4)
            assert cache.last_reused <= min(where)  # the positions read always run
            if k == 2:  # the same prompt again: everything before its first option is reused
                assert cache.last_reused == min(where)
        with pytest.raises(ValueError, match="positions must give one index"):
            option_logits(model, ids, labels, positions=where[:2])


def test_choose_option_with_the_line_readout_is_the_argmax_of_the_line_scores(backend):
    for seed in range(3):
        messages = _line_messages(seed)
        reading = read_options(backend.tokenizer, messages, 4, "line")
        with torch.inference_mode(), backend.model.disable_adapter():  # the base model
            scores = option_logits(backend.model, reading.input_ids, reading.label_ids,
                                   positions=reading.positions)  # fmt: skip
        picked = backend.choose_option(messages, 4, readout="line")
        assert picked.index == int(scores.argmax())
        assert picked.logprobs == pytest.approx(torch.log_softmax(scores, 0).tolist(), abs=1e-4)
