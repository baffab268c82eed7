"""The full-episode learning benchmark end to end on the tiny model: rows, reuse, shipping."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("torch")
pytest.importorskip("peft")

from benchmarks.learning import episodes  # noqa: E402
from cosplay_agents.decision.checkpoints import load_checkpoint  # noqa: E402
from cosplay_agents.training.optim.models import tiny_causal_lm  # noqa: E402

pytestmark = pytest.mark.local


def test_rows_reuse_and_the_shipped_checkpoint(tmp_path: Path, capsys) -> None:
    folder = tmp_path / "tiny"
    model, tokenizer = tiny_causal_lm(seed=0)
    model.save_pretrained(folder)
    tokenizer.save_pretrained(folder)
    argv = [
        "--model", str(folder), "--eval-seeds", "1-2", "--max-steps", "3",
        "--train-seeds", "5-6", "--train-steps", "4", "--grpo-steps", "2", "--grpo-seeds", "7",
        "--dtype", "float32", "--threads", "1", "--out", str(tmp_path / "out"),
        "--coevolve-iterations", "2", "--coevolve-seeds", "1", "--ship", str(tmp_path / "ck"),
    ]  # fmt: skip
    episodes.main(argv)
    out = capsys.readouterr().out
    saved = json.loads((tmp_path / "out" / "results.json").read_text())["rows"]
    assert list(saved) == [
        "random", "scripted", "first legal move", "printed-effects rule", "effect learner",
        episodes.BASE, episodes.SFT, episodes.GRPO, episodes.COEVOLVE_BANK, episodes.COEVOLVE_NONE,
    ]  # fmt: skip
    llm_rows = (episodes.BASE, episodes.SFT, episodes.GRPO, episodes.COEVOLVE_BANK,
                episodes.COEVOLVE_NONE)  # fmt: skip
    for name in llm_rows:
        row = saved[name]
        assert len(row["returns"]) == 2 and row["fallbacks"] == 0 and row["decisions"] == 6
    assert "SFT+GRPO (options) - base (smollm2, options), paired by seed" in out
    assert "co-evolution, with bank - co-evolution, no bank, paired by seed" in out
    shipped = load_checkpoint(tmp_path / "ck", game="tetris", llm=f"local:{folder}")
    assert shipped.provenance["eval_seeds"] == "1-2"
    assert shipped.provenance["condition"] in llm_rows[1:]
    assert shipped.provenance["scores"]["scripted"]["n"] == 2
    # Rerun with --reuse: nothing is trained again, the same rows come back.
    adapter = tmp_path / "out" / "sft" / "adapters" / "action_taking" / "adapter_model.safetensors"
    stamp = adapter.stat().st_mtime_ns
    episodes.main([*argv, "--reuse"])
    again = json.loads((tmp_path / "out" / "results.json").read_text())["rows"]
    assert adapter.stat().st_mtime_ns == stamp
    assert again[episodes.SFT]["returns"] == saved[episodes.SFT]["returns"]
    # A changed recipe is trained again (its rows are not the old ones).
    episodes.main([*argv, "--reuse", "--lr", "1e-3", "--grpo-steps", "0",
                   "--coevolve-iterations", "0"])  # fmt: skip
    assert adapter.stat().st_mtime_ns != stamp
