"""The local transformers backend on a tiny random Llama with a tokenizer trained offline."""

import asyncio
import subprocess
import sys

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("transformers")
pytest.importorskip("peft")

from tiny_llama import chatml_tokenizer, save_lora, save_tiny_llama  # noqa: E402

from cosplay_agents.llm import ModelNotFoundError  # noqa: E402
from cosplay_agents.llm.local_backend import LocalBackend  # noqa: E402

pytestmark = pytest.mark.local

MSG = [{"role": "user", "content": "The board shows a 2 and a 4. Which way?"}]
CHOICES = ["left", "right", "up", "down"]


def build_tiny_model(folder):
    """A tiny random Llama, its tokenizer and two LoRA adapters (distinct weights), saved."""
    corpus = [f"move {d} to merge {2**i} tiles on the board" for i in range(12)
              for d in CHOICES] * 4  # fmt: skip
    # Only the corpus's (ASCII) bytes: every token then decodes to whole characters.
    base = save_tiny_llama(folder, chatml_tokenizer(corpus, 400), 256)
    adapters = {}
    for i, name in enumerate(["action_taking", "skill_selection"]):
        targets = ["q_proj", "v_proj", "down_proj"]
        adapters[name] = save_lora(base, folder / name, seed=100 + i, target_modules=targets)
    return base, adapters


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return build_tiny_model(tmp_path_factory.mktemp("tiny"))


@pytest.fixture(scope="module")
def backend(tiny):
    base, adapters = tiny
    return LocalBackend(base, adapters=adapters, seed=0)


def test_greedy_is_deterministic_and_global_rng_untouched(backend):
    state = torch.get_rng_state()
    first = backend.chat(MSG, max_tokens=12)
    second = backend.chat(MSG, max_tokens=12, seed=123)
    assert first.texts == second.texts
    assert first.finish_reasons[0] in ("stop", "length")
    assert torch.equal(state, torch.get_rng_state())


def test_seeded_sampling(backend, tiny):
    opts = {"max_tokens": 16, "temperature": 1.0, "n": 3}
    a = backend.chat(MSG, seed=5, **opts)
    b = backend.chat(MSG, seed=5, **opts)
    c = backend.chat(MSG, seed=6, **opts)
    assert a.texts == b.texts
    assert a.texts != c.texts
    assert len(set(a.texts)) > 1  # the n samples differ from one another
    # Without a seed, the backend's own generator (seed=0) supplies one: reproducible per instance.
    fresh = [LocalBackend(tiny[0], seed=0) for _ in range(2)]
    runs = [[f.chat(MSG, **opts).texts for _ in range(2)] for f in fresh]
    assert runs[0] == runs[1]
    assert runs[0][0] != runs[0][1]


def test_sampling_is_deterministic_across_processes(backend, tiny):
    code = (
        "import sys\n"
        "from cosplay_agents.llm.local_backend import LocalBackend\n"
        "b = LocalBackend(sys.argv[1])\n"
        "r = b.chat([{'role': 'user', 'content': sys.argv[2]}], max_tokens=16,"
        " temperature=1.0, seed=11)\n"
        "print(repr(r.text))\n"
    )
    out = subprocess.run([sys.executable, "-c", code, str(tiny[0]), MSG[0]["content"]],
                         capture_output=True, text=True, check=True)  # fmt: skip
    here = LocalBackend(tiny[0]).chat(MSG, max_tokens=16, temperature=1.0, seed=11)
    assert out.stdout.strip().splitlines()[-1] == repr(here.text)


def test_adapters_differ_and_switching_is_exact(backend):
    assert backend.adapters == ["action_taking", "skill_selection"]
    scores = {name: backend.chat(MSG, choices=CHOICES, adapter=name).scores
              for name in (None, "action_taking", "skill_selection")}  # fmt: skip
    assert scores[None] != scores["action_taking"] != scores["skill_selection"]
    assert scores[None] != scores["skill_selection"]
    # switch back and forth: every adapter gives exactly its first answer again
    for name in ("skill_selection", None, "action_taking", None):
        assert backend.chat(MSG, choices=CHOICES, adapter=name).scores == scores[name]
    texts = {name: backend.chat(MSG, max_tokens=12, adapter=name).text
             for name in (None, "action_taking", "skill_selection")}  # fmt: skip
    assert len(set(texts.values())) == 3
    usage = backend.meter.drain()["by_adapter"]
    assert usage["action_taking"]["calls"] == 3 and usage["base"]["calls"] >= 4


def test_unknown_adapter_is_an_error(backend, tiny):
    with pytest.raises(ModelNotFoundError, match="no adapter 'ghost'.*action_taking"):
        backend.chat(MSG, adapter="ghost")
    with pytest.raises(ModelNotFoundError, match="loaded: none"):
        LocalBackend(tiny[0]).chat(MSG, adapter="action_taking")
    with pytest.raises(ModelNotFoundError, match="no model folder"):
        LocalBackend(tiny[0] / "missing")


def test_constrained_choice_scores_are_the_exact_log_likelihoods(backend):
    result = backend.chat(MSG, choices=CHOICES, adapter="action_taking")
    assert result.constraint == "loglik"
    assert result.choice in CHOICES and result.texts == [result.choice]
    tok, model = backend.tokenizer, backend.model
    model.set_adapter("action_taking")
    prompt = tok.apply_chat_template(MSG, add_generation_prompt=True, tokenize=False)
    prompt_ids = tok(prompt, add_special_tokens=False)["input_ids"]
    expected = []
    with torch.inference_mode():
        for choice in CHOICES:
            tail = tok(choice, add_special_tokens=False)["input_ids"] + [tok.eos_token_id]
            ids = torch.tensor([prompt_ids + tail])
            logp = torch.log_softmax(model(input_ids=ids).logits[0].float(), dim=-1)
            expected.append(sum(float(logp[len(prompt_ids) - 1 + j, t])
                                for j, t in enumerate(tail)))  # fmt: skip
    assert result.scores == pytest.approx(expected, abs=1e-4)
    assert result.choice == CHOICES[max(range(4), key=expected.__getitem__)]
    assert result.usage.prompt_tokens == len(prompt_ids)
    sampled = backend.chat(MSG, choices=CHOICES, temperature=5.0, n=16, seed=1)
    assert set(sampled.chosen) <= set(CHOICES) and len(set(sampled.chosen)) > 1


def test_batched_generation_matches_single_calls(backend):
    convs = [MSG, [{"role": "user", "content": "up"}],
             [{"role": "system", "content": "Be brief."},
              {"role": "user", "content": "rotate?"}]]  # fmt: skip
    batched = backend.chat_batch(convs, max_tokens=10)
    single = [backend.chat(c, max_tokens=10) for c in convs]
    assert [r.text for r in batched] == [r.text for r in single]
    assert [r.usage.prompt_tokens for r in batched] == [r.usage.prompt_tokens for r in single]


def test_stop_strings_and_async(backend):
    opts = {"max_tokens": 24, "temperature": 1.0, "seed": 3}
    free = backend.chat(MSG, **opts)
    assert len(free.text) > 4
    stop = free.text[2:4]
    cut = backend.chat(MSG, stop=[stop], **opts)
    assert cut.text == free.text[: free.text.index(stop)]
    assert cut.finish_reasons == ["stop"]
    result = asyncio.run(backend.achat(MSG, **opts))
    assert result.texts == free.texts


def _exact_scores(backend, messages, choices):
    """Each choice's log-likelihood from a plain forward pass over prompt + choice."""
    tok, model = backend.tokenizer, backend.model
    prompt = tok.apply_chat_template(messages, add_generation_prompt=True, tokenize=False)
    prompt_ids = tok(prompt, add_special_tokens=False)["input_ids"]
    out = []
    with torch.inference_mode(), model.disable_adapter():
        for choice in choices:
            tail = tok(choice, add_special_tokens=False)["input_ids"] + [tok.eos_token_id]
            logp = torch.log_softmax(
                model(input_ids=torch.tensor([prompt_ids + tail])).logits[0], -1
            )
            out.append(sum(float(logp[len(prompt_ids) - 1 + j, t]) for j, t in enumerate(tail)))
    return prompt_ids, out


def test_multi_token_choices_scored_in_one_pass_match_plain_forwards(backend):
    from cosplay_agents.llm.loglik import score_batch, score_tree

    choices = ["move left to merge 4 tiles", "up", "move down", "right to merge 2 tiles on"]
    prompt_ids, expected = _exact_scores(backend, MSG, choices)
    assert max(len(backend.tokenizer(c)["input_ids"]) for c in choices) >= 4  # real tails
    result = backend.chat(MSG, choices=choices)
    assert result.scores == pytest.approx(expected, abs=1e-4)
    tok, model = backend.tokenizer, backend.model
    tails = [tok(c, add_special_tokens=False)["input_ids"] + [tok.eos_token_id] for c in choices]
    with torch.inference_mode(), model.disable_adapter():
        out = model(input_ids=torch.tensor([prompt_ids]), use_cache=True)
        first = torch.log_softmax(out.logits[0, -1].float(), dim=-1)
        cache = getattr(out, "cache", None) or out.past_key_values
        kw = backend._cache_kw  # the forward's name for the cache in this transformers
        # A tiny per-pass budget forces several passes; the cache is cropped back after each.
        grouped = score_tree(model, cache, first, tails, len(prompt_ids), kw,
                             max_tokens=3)  # fmt: skip
        assert cache.get_seq_length() == len(prompt_ids)
        batched = score_batch(model, cache, first, tails, len(prompt_ids), kw,
                              tok.pad_token_id, max_batch=2)  # fmt: skip
    assert grouped == pytest.approx(expected, abs=1e-4)
    assert batched == pytest.approx(expected, abs=1e-4)
