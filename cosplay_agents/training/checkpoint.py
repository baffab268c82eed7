"""Atomic, exactly-resumable checkpoints of a co-evolution run.

Layout under a run's ``checkpoints/`` folder::

    iter-0003/
        adapters/          every LoRA adapter (PEFT format) + cosplay_adapters.json
        optimizer.pt       AdamW state of every adapter (torch.save, loaded weights_only)
        bank.json          the skill bank as it was after this iteration (if any)
        state.json         iteration, loop state, adapter versions, trainer random stream
    latest                 text file naming the newest complete iteration folder

Each iteration folder is built in a temporary sibling and renamed into place, and ``latest``
is replaced with ``os.replace`` only after that, so a run killed at any instant resumes from
the last complete iteration. The trainer's random stream is part of the state (and the GRPO
trainer never touches torch's global stream), so a resumed run's next update is bit-for-bit
the one the uninterrupted run makes.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cosplay_agents.core.atomic import write_text_atomic
from cosplay_agents.training.adapters import AdapterModel, atomic_directory
from cosplay_agents.training.grpo import GRPOTrainer

__all__ = ["Checkpoint", "latest_checkpoint", "load_checkpoint", "save_checkpoint"]

_LATEST = "latest"


@dataclass(frozen=True)
class Checkpoint:
    """What :func:`load_checkpoint` restored besides the weights and the optimiser."""

    path: Path
    iteration: int
    state: dict[str, Any]
    bank: dict[str, Any] | None


def save_checkpoint(
    root: str | os.PathLike[str],
    iteration: int,
    model: AdapterModel,
    trainer: GRPOTrainer,
    *,
    state: dict[str, Any] | None = None,
    bank: dict[str, Any] | None = None,
) -> Path:
    """Write iteration ``iteration``'s checkpoint under ``root`` and point ``latest`` at it."""
    import torch  # optional `local` extra (torch), loaded on use

    root = Path(root)
    target = root / f"iter-{iteration:04d}"
    full = trainer.state_dict()
    with atomic_directory(target) as tmp:
        model.save(tmp / "adapters")
        torch.save(full["optimizers"], tmp / "optimizer.pt")
        if bank is not None:
            (tmp / "bank.json").write_text(json.dumps(bank, sort_keys=True))
        doc = {
            "iteration": iteration,
            "state": state or {},
            "versions": full["versions"],
            "rng": full["rng"],
            "active": model.active,
        }
        (tmp / "state.json").write_text(json.dumps(doc, sort_keys=True, indent=1))
    write_text_atomic(root / _LATEST, target.name + "\n")
    return target


def latest_checkpoint(root: str | os.PathLike[str]) -> Path | None:
    """The newest complete checkpoint under ``root``, or ``None`` when there is none."""
    pointer = Path(root) / _LATEST
    if not pointer.is_file():
        return None
    path = Path(root) / pointer.read_text().strip()
    return path if (path / "state.json").is_file() else None


def load_checkpoint(
    path: str | os.PathLike[str], model: AdapterModel, trainer: GRPOTrainer
) -> Checkpoint:
    """Restore adapter weights, optimiser states, versions and rng into ``model``/``trainer``."""
    import torch  # optional `local` extra (torch), loaded on use

    folder = Path(path)
    doc = json.loads((folder / "state.json").read_text())
    model.load_weights(folder / "adapters")
    optimizers = torch.load(folder / "optimizer.pt", weights_only=True)
    trainer.load_state_dict(
        {"optimizers": optimizers, "versions": doc["versions"], "rng": doc["rng"]}
    )
    model.activate(doc.get("active", model.active))
    bank_file = folder / "bank.json"
    bank = json.loads(bank_file.read_text()) if bank_file.is_file() else None
    return Checkpoint(folder, int(doc["iteration"]), dict(doc["state"]), bank)
