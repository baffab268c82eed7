"""Checkpoints are atomic, and a resumed run's next step equals the uninterrupted one."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).parent


@pytest.mark.local
@pytest.mark.slow
def test_resume_in_new_process_equals_uninterrupted(tmp_path: Path) -> None:
    pytest.importorskip("torch")
    from grpo_toy import build, digest, step_once

    from cosplay_agents.training.optim.checkpoint import latest_checkpoint, save_checkpoint

    am, trainer, prompts, good = build()
    step_once(trainer, prompts, good)
    step_once(trainer, prompts, good)
    saved = save_checkpoint(tmp_path, 2, am, trainer, state={"note": "x"}, bank={"skills": []})
    assert latest_checkpoint(tmp_path) == saved
    expected = step_once(trainer, prompts, good)  # the uninterrupted third step
    env = {**os.environ, "PYTHONPATH": str(HERE), "PYTHONHASHSEED": "0"}
    out = subprocess.run(
        [sys.executable, str(HERE / "grpo_toy.py"), str(saved)],
        capture_output=True,
        text=True,
        env=env,
        check=True,
        timeout=300,
    )
    resumed = json.loads(out.stdout.strip().splitlines()[-1])
    assert resumed["digest"] == digest(am)
    assert resumed["stats"] == expected


@pytest.mark.local
def test_checkpoint_roundtrip_and_atomicity(tmp_path: Path) -> None:
    torch = pytest.importorskip("torch")
    from grpo_toy import build, digest, step_once

    from cosplay_agents.core.atomic import atomic_directory
    from cosplay_agents.training.optim.adapters import AdapterModel
    from cosplay_agents.training.optim.checkpoint import (
        latest_checkpoint,
        load_checkpoint,
        save_checkpoint,
    )

    assert latest_checkpoint(tmp_path) is None
    am, trainer, prompts, good = build()
    step_once(trainer, prompts, good)
    first = save_checkpoint(tmp_path, 1, am, trainer, state={"best": 0.5}, bank={"v": 1})
    step_once(trainer, prompts, good)
    second = save_checkpoint(tmp_path, 2, am, trainer)
    assert latest_checkpoint(tmp_path) == second and first.is_dir()

    am2, trainer2, _, _ = build()
    ck = load_checkpoint(first, am2, trainer2)
    assert (ck.iteration, ck.state, ck.bank) == (1, {"best": 0.5}, {"v": 1})
    assert trainer2.versions["action_taking"] == 1
    assert digest(am2) != digest(am)
    load_checkpoint(second, am2, trainer2)
    assert digest(am2) == digest(am)

    # a fresh base with the saved adapters attached gives the same logits
    from cosplay_agents.training.optim.models import tiny_causal_lm

    base, tok = tiny_causal_lm(seed=0)
    reloaded = AdapterModel.load(base, tok, second / "adapters")
    assert digest(reloaded) == digest(am)
    ids = torch.tensor([prompts[0]])
    am.peft.eval()
    reloaded.peft.eval()
    with torch.no_grad():
        for name in am.names:
            am.activate(name)
            reloaded.activate(name)
            assert torch.allclose(
                am.peft(input_ids=ids).logits, reloaded.peft(input_ids=ids).logits
            )

    # a failure while writing leaves the previous version in place and no temp folder
    with pytest.raises(RuntimeError, match="boom"):
        with atomic_directory(second) as tmp:
            (tmp / "partial").write_text("x")
            raise RuntimeError("boom")
    assert (second / "state.json").is_file() and not (second / "partial").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["iter-0001", "iter-0002", "latest"]
