"""Cold-start SFT: decision and skill-bank adapters learn the teacher's replies, one at a time."""

from __future__ import annotations

import json
from collections import Counter
from functools import cache

import pytest

from cosplay_agents.core.trajectory import Trajectory


@cache
def _scripted_trajectories(n: int = 4, steps: int = 20) -> tuple[Trajectory, ...]:
    from cosplay_agents.baselines import make_baseline
    from cosplay_agents.training.rollout.episodes import play_episodes

    eps = play_episodes(
        "2048", lambda s, k: make_baseline("scripted", "2048", s), list(range(n)), steps
    )
    out = []
    for e in eps:
        final = e.result.final_info.get("player", {}).get("predicates", {})
        meta = {"final_predicates": {"player": dict(final)}}
        out.append(Trajectory(f"t{e.seed}", "2048", e.seed, {"player": "s"}, e.result.steps, meta))
    return tuple(out)


def test_teacher_reply_renders_each_hooks_format() -> None:
    from cosplay_agents.skills.llm_hooks import ask_json, choose
    from cosplay_agents.training.credit.bank_rewards import score_curator
    from cosplay_agents.training.rollout.bank_teacher import BankTeacher, teacher_reply

    ctx = {"stage": "segmentation", "default": "S0002", "options": []}
    assert teacher_reply("segmentation", ctx) == "S0002"
    contract = {"stage": "contract", "current": ["+max_tile:up", "-board_full", "+merged"]}
    assert json.loads(teacher_reply("contract", contract)) == {
        "add": ["max_tile:up", "merged"],
        "delete": ["board_full"],
    }
    evidence = {"support": 5, "episodes": 3, "pass_rate": 0.8, "contract": ["+x"], "ok": True}
    cur = {"stage": "curator", "op": "materialise", "skills": [], "evidence": evidence}
    reply = teacher_reply("curator", cur)
    assert reply == "approve\nEvidence: support 5, episodes 3, pass rate 0.8."
    # the hooks' own parsers read the replies as the deterministic decision ...
    teacher = BankTeacher()
    msgs = [{"role": "user", "content": "Which label? Options: S0001, S0002, new."}]
    opts = ["S0001", "S0002", "new"]
    assert choose(teacher, msgs, opts, function="segmentation", context=ctx) == "S0002"
    got = ask_json(teacher, msgs, function="contract", context=contract)
    assert got == {"add": ["max_tile:up", "merged"], "delete": ["board_full"]}
    assert choose(teacher, msgs, ["approve", "veto"], function="curator", context=cur) == "approve"
    assert [e.adapter for e in teacher.examples] == ["segmentation", "contract", "curator"]
    assert teacher.examples[0].messages == (("user", msgs[0]["content"]),)
    # ... and the cited evidence earns the full evidence-based-reasons term
    with_reason, bare = score_curator([reply, "approve"], cur, None)
    assert with_reason == pytest.approx(bare + 0.35)
    with pytest.raises(KeyError, match="no teacher reply"):
        teacher_reply("protocol", {})


def test_bank_teacher_keeps_the_deterministic_bank_and_covers_three_adapters() -> None:
    from cosplay_agents.skills.bank import SkillBank
    from cosplay_agents.skills.pipeline import SkillBankAgent
    from cosplay_agents.training.rollout.bank_teacher import bank_examples

    trajs = _scripted_trajectories()
    examples, bank = bank_examples(trajs, "2048")
    plain = SkillBankAgent(SkillBank(game="2048"))
    for _ in range(2):
        plain.update(list(trajs))
    assert bank.to_dict() == plain.bank.to_dict()  # the teacher changes no decision
    counts = Counter(e.adapter for e in examples)
    assert set(counts) == {"segmentation", "contract", "curator"}, counts
    for ex in examples:
        assert ex.messages[-1] == ("user", ex.prompt)
    with pytest.raises(ValueError, match="at least one pass"):
        bank_examples(trajs, "2048", passes=0)
    from cosplay_agents.training.rollout.bank_teacher import scripted_bank_examples

    assert scripted_bank_examples("2048", trajs, 4, 20)[0] == examples  # enough: nothing played
    topped = Counter(e.adapter for e in scripted_bank_examples("2048", [], 4, 20)[0])
    assert topped == {"segmentation": 1, "contract": 1, "curator": 1}


@pytest.mark.local
def test_sft_lowers_reply_loss_and_touches_only_the_trained_adapter() -> None:
    torch = pytest.importorskip("torch")
    from grpo_toy import digest

    from cosplay_agents.training.optim.adapters import AdapterModel, LoraSettings
    from cosplay_agents.training.optim.models import tiny_causal_lm
    from cosplay_agents.training.optim.sft import SFTConfig, reply_loss, train_sft
    from cosplay_agents.training.rollout.bank_teacher import bank_examples

    torch.set_num_threads(1)  # small models: a second thread only spins on 2 shared cores
    examples, _ = bank_examples(_scripted_trajectories(), "2048")
    model, tok = tiny_causal_lm(seed=0)
    am = AdapterModel(model, tok, settings=LoraSettings(r=8, alpha=16))
    base = {n: p.detach().clone() for n, p in am.peft.named_parameters() if "lora_" not in n}
    config = SFTConfig(lr=1e-2, epochs=4, batch_size=2, max_length=512)
    for adapter in ("segmentation", "contract", "curator"):
        mine = [e for e in examples if e.adapter == adapter]
        before_loss, before = reply_loss(am, mine, 512), digest(am)
        history = train_sft(am, mine, config)
        after_loss, after = reply_loss(am, mine, 512), digest(am)
        assert list(history) == [adapter] and len(history[adapter]) == 4
        assert after_loss < 0.7 * before_loss, (adapter, before_loss, after_loss)
        assert after[adapter] != before[adapter]
        assert {k: v for k, v in after.items() if k != adapter} == {
            k: v for k, v in before.items() if k != adapter
        }
    for n, p in am.peft.named_parameters():
        if "lora_" not in n:
            assert torch.equal(p, base[n]), n
    with pytest.raises(ValueError, match="at least one example"):
        reply_loss(am, [])


def test_minibatches_and_checkpointing_give_the_whole_batch_update() -> None:
    """One pass of four examples, four passes of one, and checkpointed passes: the same step."""
    torch = pytest.importorskip("torch")
    from cosplay_agents.training.optim.adapters import AdapterModel, LoraSettings
    from cosplay_agents.training.optim.models import tiny_causal_lm
    from cosplay_agents.training.optim.sft import SFTConfig, SFTExample, train_sft

    torch.set_num_threads(1)
    # replies of different lengths, so an unweighted mean of pass means would differ
    examples = [
        SFTExample("action_taking", f"Board {i} " * (3 + i), "ACTION: " + "up " * (1 + 3 * i))
        for i in range(4)
    ]
    weights = {}
    runs = (("whole", 4, False, 1.0), ("one", 1, False, 1.0), ("checkpointed", 2, True, 1.0),
            ("weighted whole", 4, False, 5.0), ("weighted one", 1, False, 5.0))  # fmt: skip
    for name, minibatch, checkpointed, decision_weight in runs:
        model, tok = tiny_causal_lm(seed=0)
        am = AdapterModel(model, tok, settings=LoraSettings(r=4, alpha=8, dropout=0.0))
        config = SFTConfig(lr=1e-2, epochs=2, batch_size=4, max_length=256, minibatch=minibatch,
                           activation_checkpointing=checkpointed,
                           decision_weight=decision_weight)  # fmt: skip
        train_sft(am, examples, config)
        weights[name] = {n: p.detach().clone() for n, p in am.parameters("action_taking").items()}
        base = am.peft.get_base_model()
        on = getattr(base, "is_activation_checkpointing", None)
        assert not (on if on is not None else base.is_gradient_checkpointing)  # switched off
    for name, same_as in (("one", "whole"), ("checkpointed", "whole"),
                          ("weighted one", "weighted whole")):  # fmt: skip
        for key, value in weights[same_as].items():
            torch.testing.assert_close(weights[name][key], value, rtol=1e-4, atol=1e-6)
    weighted, even = weights["weighted whole"], weights["whole"]
    assert any(not torch.equal(weighted[k], even[k]) for k in even)  # the weights do count
    with pytest.raises(ValueError, match="minibatch must be a positive integer"):
        SFTConfig(minibatch=0)
    for bad in (0, -1.0, True, "10"):
        with pytest.raises(ValueError, match="decision_weight must be a number > 0"):
            SFTConfig(decision_weight=bad)  # type: ignore[arg-type]


@pytest.mark.slow  # three fresh processes, each importing torch and transformers
def test_the_sft_memory_benchmark_runs_every_configuration() -> None:
    """benchmarks/sft_memory.py on the tiny model: three rows, the same loss in each."""
    import re
    import subprocess
    import sys
    from pathlib import Path

    pytest.importorskip("torch")
    script = Path(__file__).resolve().parents[2] / "benchmarks" / "sft_memory.py"
    out = subprocess.run(
        [sys.executable, str(script), "--model", "tiny", "--prompt-tokens", "120"],
        capture_output=True, text=True, timeout=300, check=True,
    ).stdout  # fmt: skip
    rows = re.findall(r"^(minibatch=\S+(?: \(\w+\)| \+ checkpointing))\s+\d+\s+[\d.]+\s+([\d.]+)",
                      out, flags=re.M)  # fmt: skip
    assert [name for name, _ in rows] == [
        "minibatch=4 (old)", "minibatch=1 (default)", "minibatch=1 + checkpointing"
    ]  # fmt: skip
    assert len({round(float(loss), 3) for _, loss in rows}) == 1  # the same update in each
    assert "peak RSS old/default:" in out


def test_minibatch_sets_the_examples_per_forward_pass(monkeypatch: pytest.MonkeyPatch) -> None:
    """Four examples, batch 4: minibatch 1 runs four passes of one, minibatch 4 one of four."""
    torch = pytest.importorskip("torch")
    from cosplay_agents.training.optim import sft
    from cosplay_agents.training.optim.adapters import AdapterModel, LoraSettings
    from cosplay_agents.training.optim.models import tiny_causal_lm

    torch.set_num_threads(1)
    widths: list[int] = []
    real = sft._reply_loss

    def counting(model, ids, attn, labels, weights):  # noqa: ANN001, ANN202
        widths.append(int(ids.shape[0]))
        return real(model, ids, attn, labels, weights)

    monkeypatch.setattr(sft, "_reply_loss", counting)
    examples = [sft.SFTExample("action_taking", f"Board {i}", "ACTION: up") for i in range(4)]
    model, tok = tiny_causal_lm(seed=0)
    am = AdapterModel(model, tok, settings=LoraSettings(r=4, alpha=8, dropout=0.0))
    for minibatch, expected in ((1, [1, 1, 1, 1]), (4, [4]), (3, [3, 1])):
        widths.clear()
        sft.train_sft(am, examples, sft.SFTConfig(epochs=1, batch_size=4, minibatch=minibatch))
        assert widths == expected, minibatch


def test_reply_weights_mark_the_tokens_after_the_decision_label() -> None:
    pytest.importorskip("tokenizers")
    from cosplay_agents.training.optim.models import tiny_tokenizer
    from cosplay_agents.training.optim.sft import reply_weights

    tok = tiny_tokenizer()
    reply = "INTENTION: [MERGE] keep ACTION: tidy\nACTION: 3"
    ids = tok(reply, add_special_tokens=False).input_ids
    weights = reply_weights(tok, reply, ("SKILL:", "ACTION:"), 10.0)
    assert len(weights) == len(ids) + 1 and weights[-1] == 1.0  # the end-of-turn: even
    heavy = [i for i, w in zip(ids, weights, strict=False) if w == 10.0]
    assert tok.decode(heavy) == " 3"  # after the *last* label only
    assert set(weights) == {1.0, 10.0}
    assert reply_weights(tok, reply, ("ACTION:",), 1.0) == [1.0] * (len(ids) + 1)
    assert reply_weights(tok, "approve", ("ACTION:",), 10.0) == [1.0] * (
        len(tok("approve", add_special_tokens=False).input_ids) + 1
    )
    choice = "REASONING: it merges\nSKILL: 2"  # the skill-choice format: its own label
    ids = tok(choice, add_special_tokens=False).input_ids
    weights = reply_weights(tok, choice, ("ACTION:", "SKILL:"), 10.0)
    assert tok.decode([i for i, w in zip(ids, weights, strict=False) if w == 10.0]) == " 2"


@pytest.mark.local
def test_decision_weight_teaches_the_decision_faster() -> None:
    """The same steps, the decision token weighted 20x: its own loss falls further."""
    torch = pytest.importorskip("torch")
    from cosplay_agents.training.optim import sft
    from cosplay_agents.training.optim.adapters import AdapterModel, LoraSettings
    from cosplay_agents.training.optim.models import tiny_causal_lm

    torch.set_num_threads(1)
    examples = [
        sft.SFTExample(
            "action_taking",
            f"Board {'x' * i} moves: up, down",
            f"INTENTION: [MERGE] combine equal tiles toward the corner\nACTION: {1 + i % 2}",
        )
        for i in range(8)
    ]

    def decision_loss(am: AdapterModel) -> float:
        """Cross-entropy of the decision tokens alone (weight 0 on every other token)."""
        am.activate("action_taking")
        total = []
        encoded = sft._encode_all(am.tokenizer, examples, 256, (("ACTION:",), 1.0))
        for ex, enc in zip(examples, encoded, strict=True):
            ids, attn, labels, _ = sft._pack([enc], 0, am.device)
            only = [0.0] * len(enc.ids)
            marked = sft.reply_weights(am.tokenizer, ex.reply, ("ACTION:",), 2.0)
            for k, w in enumerate(marked):
                only[enc.prompt_len + k] = 1.0 if w == 2.0 else 0.0
            with torch.no_grad():
                loss = sft._reply_loss(am, ids, attn, labels, torch.tensor([only]))
            total.append(float(loss))
        return sum(total) / len(total)

    after = {}
    for weight in (1.0, 20.0):
        model, tok = tiny_causal_lm(seed=0)
        am = AdapterModel(model, tok, settings=LoraSettings(r=8, alpha=16, dropout=0.0))
        before = decision_loss(am)
        config = sft.SFTConfig(lr=5e-3, epochs=3, batch_size=4, decision_weight=weight)
        sft.train_sft(am, examples, config)
        after[weight] = decision_loss(am)
    assert after[20.0] < after[1.0] < before, (before, after)
