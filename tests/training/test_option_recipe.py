"""The constrained-choice recipe: examples show what the agent saw; train, save, play back."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("peft")

from cosplay_agents.decision.agent import SkillAgent  # noqa: E402
from cosplay_agents.llm.local_backend import LocalBackend  # noqa: E402
from cosplay_agents.llm.options import option_logits, read_options  # noqa: E402
from cosplay_agents.training.optim.choice import ChoiceConfig  # noqa: E402
from cosplay_agents.training.optim.models import tiny_causal_lm  # noqa: E402
from cosplay_agents.training.option_recipe import (  # noqa: E402
    OPTION_ADAPTER,
    OPTION_AGENT,
    RECIPE_FILE,
    GrpoStage,
    OptionRecipe,
    grpo_option_adapter,
    label_states,
    option_examples,
    option_groups,
    play_option_agent,
    train_option_adapter,
    write_option_checkpoint,
)
from cosplay_agents.training.rollout.teacher_values import collect_states  # noqa: E402

pytestmark = pytest.mark.local

RECIPE = OptionRecipe(
    model="tiny",
    train_seeds=(5, 6),
    max_steps=6,
    sft=ChoiceConfig(epochs=2, batch_size=4),
    dtype="float32",
)


@pytest.fixture(scope="module")
def tiny_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("tiny")
    model, tokenizer = tiny_causal_lm(seed=0)
    model.save_pretrained(folder)
    tokenizer.save_pretrained(folder)
    return folder


def test_examples_show_exactly_what_the_option_agent_saw(tiny_folder: Path) -> None:
    """The model's own play, labelled: each example's prompt is the agent's recorded prompt."""
    backend = LocalBackend(tiny_folder)
    agent = SkillAgent(backend, "tetris", seed=11, **(OPTION_AGENT | {"use_adapters": False}))
    states = collect_states("tetris", {"model": agent}, seeds=[11], max_steps=5)
    examples = option_examples(states, backend.tokenizer, temperature=2.0, seed=11)
    assert len(examples) == len(agent.records) == 5
    for example, record in zip(examples, agent.records, strict=True):
        text = backend.tokenizer.apply_chat_template(
            record.prompt, add_generation_prompt=True, tokenize=False
        )
        assert (
            list(example.input_ids)
            == backend.tokenizer(text, add_special_tokens=False)["input_ids"]
        )
        reading = read_options(backend.tokenizer, record.prompt, len(record.options), "line")
        assert example.positions == reading.positions and len(set(reading.positions)) > 1
        assert example.label_ids == reading.label_ids
    assert agent.counts["fallbacks"] == 0
    # What played is the line readout: the agent's greedy pick is the argmax of the example's
    # scores, and the letter readout would have picked otherwise somewhere (so this can fail).
    letter_differs = False
    for example, record in zip(examples, agent.records, strict=True):
        picked = record.options.index(record.action_text)
        with torch.inference_mode():
            line = option_logits(backend.model, example.input_ids, example.label_ids,
                                 positions=example.positions)  # fmt: skip
        assert picked == int(line.argmax())
        letter = read_options(backend.tokenizer, record.prompt, len(record.options), "letter")
        with torch.inference_mode():
            by_letter = option_logits(backend.model, letter.input_ids, letter.label_ids)
        letter_differs |= int(by_letter.argmax()) != picked
    assert letter_differs


def test_an_unknown_readout_is_refused_naming_the_accepted(tiny_folder: Path) -> None:
    with pytest.raises(ValueError, match=r"readout must be one of \['letter', 'line'\]"):
        SkillAgent(LocalBackend(tiny_folder), "tetris", decide="option", readout="column")


def test_soft_targets_are_distributions_that_sharpen_with_the_temperature() -> None:
    states = label_states(RECIPE)
    _, tokenizer = tiny_causal_lm(seed=0)
    soft = option_examples(states, tokenizer, temperature=2.0, seed=0)
    sharp = option_examples(states, tokenizer, temperature=1e-3, seed=0)
    assert len(soft) == len(sharp) == len(states)
    for warm, cold in zip(soft, sharp, strict=True):
        assert warm.input_ids == cold.input_ids  # the same seed shuffles the same way
        assert sum(warm.target) == pytest.approx(1.0) and min(warm.target) > 0
        assert int(np.argmax(warm.target)) == int(np.argmax(cold.target))
        assert max(cold.target) > 0.99 or sorted(cold.target)[-2] > 0.3  # one-hot, or a tie


def test_train_save_and_play_back_the_adapter(tiny_folder: Path, tmp_path: Path) -> None:
    summary = train_option_adapter(RECIPE, tmp_path)
    saved = json.loads((tmp_path / RECIPE_FILE).read_text())
    assert saved == summary and saved["examples"] == saved["states"] > 0
    assert len(saved["sft_loss"]) >= 2
    backend = LocalBackend(
        tiny_folder, adapters={OPTION_ADAPTER: tmp_path / "adapters" / OPTION_ADAPTER}
    )
    rows = play_option_agent(backend, "tetris", [21, 22], 4, trained=True)
    assert [r["seed"] for r in rows] == [21, 22]
    for row in rows:
        assert row["decisions"] == row["steps"] == 4 and row["fallbacks"] == 0
        assert all(0 <= p < n for p, n in zip(row["picks"], row["options"], strict=True))
    usage = backend.meter.drain()
    assert OPTION_ADAPTER in usage["by_adapter"]


def test_a_shipped_checkpoint_plays_through_cosplay_bench(
    tiny_folder: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Train, ship, then ``cosplay bench --checkpoint``: the trained adapter plays, only Tetris."""
    from cosplay_agents.cli import main
    from cosplay_agents.decision.checkpoints import load_checkpoint
    from cosplay_agents.harness.run.records import iter_records

    train_option_adapter(RECIPE, tmp_path / "run")
    llm = f"local:{tiny_folder}"
    shipped = write_option_checkpoint(
        tmp_path / "ck", tmp_path / "run", base_model=llm, provenance={"command": "test"}
    )
    assert shipped.agent_options["decide"] == "option"
    assert load_checkpoint(tmp_path / "ck", game="tetris", llm=llm).provenance["command"] == "test"
    run = tmp_path / "bench"
    rc = main(["bench", "--suite", "smoke", "--agents", "cosplay", "--llm", llm,
               "--checkpoint", str(tmp_path / "ck"), "--games", "tetris,2048",
               "--episodes", "1", "--max-steps", "3", "--run-dir", str(run), "--quiet",
               "--no-plots", "--no-trajectories"])  # fmt: skip
    out = capsys.readouterr().out
    assert rc == 0
    records = list(iter_records(run))
    assert [r["game"] for r in records] == ["tetris"]  # a Tetris checkpoint plays no 2048
    assert records[0]["agent"] == f"cosplay ({llm} + checkpoint ck)"
    assert f"cosplay ({llm} + checkpoint ck)" in out
    # A corrupt adapter is refused before any episode, naming the file.
    weights = next((tmp_path / "ck" / "adapters").rglob("*.safetensors"))
    weights.write_bytes(weights.read_bytes()[:-8])
    rc = main(["bench", "--suite", "smoke", "--agents", "cosplay", "--llm", llm,
               "--checkpoint", str(tmp_path / "ck"), "--games", "tetris",
               "--run-dir", str(tmp_path / "bench2"), "--quiet"])  # fmt: skip
    assert rc == 2
    assert "adapter_model.safetensors is corrupt" in capsys.readouterr().err
    assert not (tmp_path / "bench2" / "records").exists()


def test_grpo_trains_the_sft_adapter_on_its_own_play(tiny_folder: Path, tmp_path: Path) -> None:
    train_option_adapter(RECIPE, tmp_path / "sft")
    backend = LocalBackend(
        tiny_folder, adapters={OPTION_ADAPTER: tmp_path / "sft" / "adapters" / OPTION_ADAPTER}
    )
    stage = GrpoStage(seeds=(41, 42), max_steps=4, steps=3, groups_per_step=3)
    summary = grpo_option_adapter(
        RECIPE, stage, tmp_path / "sft", tmp_path / "grpo", backend=backend
    )
    assert summary["states"] == 8 and len(summary["updates"]) == 3  # 2 episodes x 4 moves
    assert summary["sft"]["examples"] > 0 and summary["grpo"]["steps"] == 3
    for update in summary["updates"]:
        assert set(update) == {"loss", "kl", "entropy", "expected_reward"}
    sft = (
        tmp_path / "sft" / "adapters" / OPTION_ADAPTER / "adapter_model.safetensors"
    ).read_bytes()
    grpo = tmp_path / "grpo" / "adapters" / OPTION_ADAPTER / "adapter_model.safetensors"
    assert grpo.read_bytes() != sft  # the updates moved the weights
    # The groups are the examples' prompts, rewarded by the option values behind the targets.
    states = label_states(RECIPE)
    _, tokenizer = tiny_causal_lm(seed=0)
    groups = option_groups(states, tokenizer, seed=3)
    examples = option_examples(states, tokenizer, temperature=1e-3, seed=3)
    for group, example in zip(groups, examples, strict=True):
        assert group.example.input_ids == example.input_ids
        assert int(np.argmax(group.rewards)) == int(np.argmax(example.target))


@pytest.mark.parametrize("with_bank", [True, False])
def test_coevolution_with_and_without_the_bank(
    tiny_folder: Path, tmp_path: Path, with_bank: bool
) -> None:
    from cosplay_agents.skills.bank import SkillBank
    from cosplay_agents.training.option_coevolve import OptionCoevolution, coevolve_options

    train_option_adapter(RECIPE, tmp_path / "sft")
    schedule = OptionCoevolution(
        with_bank=with_bank, iterations=3, seeds_per_iteration=2, first_seed=51, max_steps=12,
        updates_per_iteration=2, groups_per_update=4,
    )  # fmt: skip
    lines: list[str] = []
    summary = coevolve_options(
        RECIPE, schedule, tmp_path / "sft", tmp_path / "cv",
        backend_for=lambda adapters: LocalBackend(
            tiny_folder, adapters={OPTION_ADAPTER: adapters / OPTION_ADAPTER}
        ),
        log=lines.append,
    )  # fmt: skip
    rounds = summary["rounds"]
    assert [r["seeds"] for r in rounds] == [[51, 52], [53, 54], [55, 56]]
    assert all(r["states"] > 0 and len(r["updates"]) == 2 for r in rounds)
    assert len(lines) == 3 and lines[0].startswith("round 0: return ")
    assert (tmp_path / "cv" / "adapters" / OPTION_ADAPTER).is_dir()
    assert (tmp_path / "cv" / "bank.json").exists() == with_bank
    if with_bank:  # the rules' stages found skills in the tiny model's 12-move games
        assert SkillBank.load(tmp_path / "cv" / "bank.json").active_skills()
        assert rounds[-1]["bank_skills"] > 0
        assert rounds[0]["decisions_with_skill"] == 0  # the bank starts empty
        for before, after in zip(rounds[:-1], rounds[1:], strict=True):  # each sees the last
            assert (after["decisions_with_skill"] > 0) == (before["bank_skills"] > 0)
        assert any(r["decisions_with_skill"] > 0 for r in rounds)
    else:
        assert all(r["bank_skills"] == r["decisions_with_skill"] == 0 for r in rounds)
