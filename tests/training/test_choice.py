"""SFT and GRPO on the option distribution: the target's probability rises, one adapter moves."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

torch = pytest.importorskip("torch")

from cosplay_agents.training.optim.adapters import AdapterModel, LoraSettings  # noqa: E402
from cosplay_agents.training.optim.choice import (  # noqa: E402
    ChoiceConfig,
    ChoiceExample,
    ChoiceGroup,
    choice_grpo_step,
    choice_optimizer,
    train_choice_sft,
)
from cosplay_agents.training.optim.models import tiny_causal_lm  # noqa: E402

ADAPTERS = ("choice", "other")


def _model(dropout: float = 0.0) -> AdapterModel:
    model, tok = tiny_causal_lm(seed=0)
    am = AdapterModel(model, tok, ADAPTERS, LoraSettings(r=8, alpha=16, dropout=dropout))
    am.peft.eval()  # as a model that plays is; the updates must leave it so
    return am


def _labels(am: AdapterModel) -> tuple[int, ...]:
    return tuple(am.tokenizer.convert_tokens_to_ids(list("ABCD")))


def _prompt(am: AdapterModel, i: int) -> tuple[int, ...]:
    text = f"state {i}: pick A B C or D"
    return tuple(am.tokenizer(text, add_special_tokens=False).input_ids)


def _probs(am: AdapterModel, adapter: str | None, example: ChoiceExample) -> list[float]:
    """The option distribution by a plain full forward (``None``: every adapter disabled)."""
    with torch.no_grad():
        ids = torch.tensor([example.input_ids])
        if adapter is None:
            with am.reference() as ref:
                logits = ref(input_ids=ids).logits
        else:
            am.activate(adapter)
            logits = am.peft(input_ids=ids).logits
    return torch.softmax(logits[0, -1, list(example.label_ids)].float(), -1).tolist()


def _snapshot(am: AdapterModel, name: str) -> dict[str, Any]:
    return {k: v.detach().clone() for k, v in am.parameters(name).items()}


def _same(a: dict[str, Any], b: dict[str, Any]) -> bool:
    return all(torch.equal(a[k], b[k]) for k in a)


def test_sft_on_one_hot_targets_puts_most_mass_on_the_target() -> None:
    am = _model()
    examples = [ChoiceExample.one_hot(_prompt(am, i), _labels(am), i % 4) for i in range(4)]
    before = [_probs(am, "choice", ex)[i % 4] for i, ex in enumerate(examples)]
    other = _snapshot(am, "other")
    config = ChoiceConfig(lr=5e-3, epochs=15, batch_size=4)
    losses = train_choice_sft(am, "choice", examples, config)
    assert len(losses) == 15  # one step per epoch: the batch is all four examples
    # a fresh adapter (B = 0) is the base model: the first step's loss is the base's CE
    assert losses[0] == pytest.approx(-sum(math.log(p) for p in before) / 4, rel=1e-5)
    assert losses[-1] < 0.3 * losses[0]
    after = [_probs(am, "choice", ex)[i % 4] for i, ex in enumerate(examples)]
    assert min(after) > 0.5, after
    assert _same(other, _snapshot(am, "other"))
    assert not am.peft.training and am.active == "choice"  # the mode it was in comes back


def test_sft_on_soft_targets_approaches_the_target_distribution() -> None:
    am = _model()
    target = (0.6, 0.3, 0.1, 0.0)
    examples = [ChoiceExample(_prompt(am, i), _labels(am), target) for i in range(2)]

    def kl_to_target() -> float:
        total = 0.0
        for ex in examples:
            p = _probs(am, "choice", ex)
            total += sum(t * math.log(t / q) for t, q in zip(target, p, strict=True) if t > 0)
        return total / len(examples)

    start = kl_to_target()
    losses = train_choice_sft(am, "choice", examples, ChoiceConfig(lr=5e-3, epochs=20))
    entropy = -sum(t * math.log(t) for t in target if t > 0)
    assert losses[0] - entropy == pytest.approx(start, rel=1e-4)  # CE = H(target) + KL
    assert kl_to_target() < 0.1 * start and kl_to_target() < 0.02


def test_sft_at_line_ends_raises_the_target_option_where_its_line_ends() -> None:
    am = _model()
    newline = am.tokenizer("\n", add_special_tokens=False).input_ids[0]

    def example(i: int) -> ChoiceExample:
        lines = [f"{label}: {i}, {k}" for k, label in enumerate("ABCD")]
        ids: list[int] = []
        ends = []
        for line in lines:
            ids += am.tokenizer(line + "\n", add_special_tokens=False).input_ids
            ends.append(len(ids) - 2)  # the line's last token, before its newline
        return ChoiceExample.one_hot(ids, (newline,) * 4, i % 4, ends)

    examples = [example(i) for i in range(4)]

    def prob(ex: ChoiceExample) -> float:
        with torch.no_grad():
            am.activate("choice")
            logits = am.peft(input_ids=torch.tensor([ex.input_ids])).logits[0]
        scores = logits[list(ex.positions or ()), newline].float()
        return float(torch.softmax(scores, -1)[ex.target.index(1.0)])

    before = [prob(ex) for ex in examples]
    losses = train_choice_sft(am, "choice", examples, ChoiceConfig(lr=5e-3, epochs=15))
    assert losses[0] == pytest.approx(-sum(math.log(p) for p in before) / 4, rel=1e-5)
    assert losses[-1] < 0.3 * losses[0]
    assert min(prob(ex) for ex in examples) > 0.5


def test_grpo_steps_raise_the_best_option_and_leave_the_other_adapter() -> None:
    am = _model()
    example = ChoiceExample.one_hot(_prompt(am, 0), _labels(am), 0)  # target unused by GRPO
    group = ChoiceGroup(example, (0.0, 1.0, 0.0, 0.0))
    ref = _probs(am, None, example)
    other = _snapshot(am, "other")
    config = ChoiceConfig(lr=5e-3, kl_coef=0.05)
    optimizer = choice_optimizer(am, "choice", config)
    stats = [choice_grpo_step(am, "choice", [group], config, optimizer=optimizer)]
    # before the first update the adapter is the reference: no KL, the base's own numbers
    assert stats[0]["kl"] == 0.0
    assert stats[0]["expected_reward"] == pytest.approx(ref[1], rel=1e-5)
    assert stats[0]["entropy"] == pytest.approx(-sum(p * math.log(p) for p in ref), rel=1e-5)
    adv = group.advantages(config.std_eps)
    assert stats[0]["loss"] == pytest.approx(
        -sum(p * a for p, a in zip(ref, adv, strict=True)), rel=1e-5
    )
    for _ in range(9):
        stats.append(choice_grpo_step(am, "choice", [group], config, optimizer=optimizer))
    after = _probs(am, "choice", example)
    assert after[1] > ref[1] + 0.3, (ref, after)
    assert stats[-1]["expected_reward"] > stats[0]["expected_reward"]
    assert stats[-1]["kl"] > 0
    assert _same(other, _snapshot(am, "other"))
    assert _probs(am, None, example) == pytest.approx(ref, abs=1e-6)  # the base is frozen


def test_advantages_are_group_normalised_rewards() -> None:
    example = ChoiceExample((1, 2), (3, 4, 5), (1.0, 0.0, 0.0))
    adv = ChoiceGroup(example, (1.0, 2.0, 3.0)).advantages(0.0)
    std = math.sqrt(2 / 3)  # population std
    assert adv == pytest.approx((-1 / std, 0.0, 1 / std))
    assert ChoiceGroup(example, (2.0, 2.0, 2.0)).advantages(1e-6) == (0.0, 0.0, 0.0)


def test_bad_input_is_a_value_error_naming_the_field() -> None:
    with pytest.raises(ValueError, match=r"ChoiceExample\.target must be a probability"):
        ChoiceExample((1, 2), (3, 4), (0.5, 0.6))
    with pytest.raises(ValueError, match=r"ChoiceExample\.target must be a probability"):
        ChoiceExample((1, 2), (3, 4), (1.5, -0.5))
    with pytest.raises(ValueError, match=r"ChoiceExample\.target has 3 entries but label_ids"):
        ChoiceExample((1, 2), (3, 4), (0.5, 0.25, 0.25))
    with pytest.raises(ValueError, match=r"ChoiceExample\.input_ids is empty"):
        ChoiceExample((), (3, 4), (0.5, 0.5))
    with pytest.raises(ValueError, match=r"ChoiceExample\.label_ids is empty"):
        ChoiceExample((1,), (), ())
    with pytest.raises(ValueError, match=r"ChoiceExample\.label_ids repeats"):
        ChoiceExample((1,), (3, 3), (0.5, 0.5))
    with pytest.raises(ValueError, match=r"ChoiceExample\.input_ids must hold integer"):
        ChoiceExample((1.5,), (3, 4), (0.5, 0.5))
    with pytest.raises(ValueError, match="index 2 is not one of the 2 options"):
        ChoiceExample.one_hot((1,), (3, 4), 2)
    with pytest.raises(ValueError, match=r"ChoiceExample\.positions has 1 entries"):
        ChoiceExample((1, 2), (3, 3), (0.5, 0.5), (1,))
    with pytest.raises(ValueError, match=r"ChoiceExample\.positions must lie in 0\.\.1"):
        ChoiceExample((1, 2), (3, 3), (0.5, 0.5), (0, 2))
    with pytest.raises(ValueError, match=r"ChoiceExample\.positions repeats"):
        ChoiceExample((1, 2), (3, 3), (0.5, 0.5), (1, 1))
    # The line readout reads one token at several positions: a repeated token is fine there.
    assert ChoiceExample((1, 2), (3, 3), (0.5, 0.5), [0, 1]).positions == (0, 1)
    example = ChoiceExample([1, 2], [3, 4], [0.5, 0.5])
    assert example.input_ids == (1, 2) and example.target == (0.5, 0.5)  # lists become tuples
    with pytest.raises(ValueError, match=r"ChoiceGroup\.rewards has 3 entries"):
        ChoiceGroup(example, (1.0, 0.0, 2.0))
    with pytest.raises(ValueError, match=r"ChoiceGroup\.rewards must be finite"):
        ChoiceGroup(example, (1.0, math.nan))
    with pytest.raises(ValueError, match=r"ChoiceConfig\.batch_size must be a positive"):
        ChoiceConfig(batch_size=0)
    with pytest.raises(ValueError, match=r"ChoiceConfig\.lr must be a number > 0"):
        ChoiceConfig(lr=0.0)
    with pytest.raises(ValueError, match=r"ChoiceConfig\.kl_coef must be a number >= 0"):
        ChoiceConfig(kl_coef=-1.0)
    am = _model()
    with pytest.raises(ValueError, match="train_choice_sft: examples is empty"):
        train_choice_sft(am, "choice", [])
    with pytest.raises(ValueError, match="choice_grpo_step: groups is empty"):
        choice_grpo_step(am, "choice", [])
    with pytest.raises(ValueError, match="groups must hold ChoiceGroups, got ChoiceExample"):
        choice_grpo_step(am, "choice", [example])
    with pytest.raises(KeyError, match="unknown adapter"):
        train_choice_sft(am, "nope", [example])


def test_same_seed_same_losses_and_the_global_stream_untouched() -> None:
    def run(seed: int) -> tuple[list[float], float]:
        am = _model(dropout=0.1)
        examples = [ChoiceExample.one_hot(_prompt(am, i), _labels(am), i % 4) for i in range(5)]
        config = ChoiceConfig(lr=5e-3, epochs=3, batch_size=2, seed=seed)
        losses = train_choice_sft(am, "choice", examples, config)
        group = ChoiceGroup(examples[0], (0.0, 1.0, 0.5, 0.0))
        return losses, choice_grpo_step(am, "choice", [group], config)["loss"]

    state = torch.random.get_rng_state()
    first = run(0)
    assert torch.equal(state, torch.random.get_rng_state())
    assert len(first[0]) == 9  # 3 epochs of batches of 2, 2, 1
    assert run(0) == first
    assert run(1)[0] != first[0]


@pytest.mark.parametrize("readout", ["letter", "line"])
def test_the_speed_benchmark_runs_on_the_tiny_model(readout: str) -> None:
    script = Path(__file__).resolve().parents[2] / "benchmarks" / "choice_sft_speed.py"
    command = [sys.executable, str(script), "--model", "tiny", "--examples", "4"]
    command += ["--dtypes", "float32", "--threads", "1", "--readout", readout]
    proc = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert f"readout={readout}" in proc.stdout
    rows = [line for line in proc.stdout.splitlines() if line.startswith("float32")]
    assert len(rows) == 1 and rows[0].split()[-1] in ("met", "missed"), proc.stdout
