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

Loading checks every file (state, manifest, each adapter's tensors, the optimiser states, the
random stream, the bank) against the live model and trainer before it changes either, so a
damaged or mismatched checkpoint is one :class:`CheckpointError` naming the file and leaves
the run exactly as it was.
"""

from __future__ import annotations

import copy
import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from cosplay_agents.core.atomic import atomic_directory, write_text_atomic
from cosplay_agents.training.optim.adapters import MANIFEST, AdapterModel
from cosplay_agents.training.optim.grpo import GRPOTrainer

__all__ = [
    "Checkpoint",
    "CheckpointError",
    "latest_checkpoint",
    "load_checkpoint",
    "save_checkpoint",
]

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
    try:
        name = pointer.read_text(encoding="utf-8").strip()
    except (OSError, UnicodeDecodeError) as exc:
        raise CheckpointError(pointer, f"unreadable pointer ({exc})") from None
    path = Path(root) / name
    return path if name and (path / "state.json").is_file() else None


def load_checkpoint(
    path: str | os.PathLike[str], model: AdapterModel, trainer: GRPOTrainer
) -> Checkpoint:
    """Restore adapter weights, optimiser states, versions and rng into ``model``/``trainer``.

    Everything is read and checked first (state, manifest, every adapter's tensors against
    the live adapter's names and shapes, every optimiser state against its optimiser, the
    random stream, the bank); only then is the live model touched. So a bad checkpoint is one
    :class:`CheckpointError` naming the file, and the model and trainer are exactly as before.

    Raises:
        CheckpointError: a file is missing, unreadable or does not fit this model/trainer.
    """
    staged = _stage(Path(path), model, trainer)
    backup = _snapshot(model, trainer)
    try:
        _apply(staged, model, trainer)
    except Exception:  # checked above; should it still fail, leave the run as it was
        _apply(backup, model, trainer)
        raise
    return Checkpoint(Path(path), staged.iteration, staged.state, staged.bank)


class CheckpointError(ValueError):
    """A checkpoint cannot be loaded; ``path`` is the file at fault."""

    def __init__(self, path: str | os.PathLike[str], reason: str) -> None:
        super().__init__(f"checkpoint file {path}: {reason}")
        self.path = Path(path)
        self.reason = reason


@dataclass
class _Staged:
    """A checkpoint read and checked in full, not yet applied."""

    iteration: int
    state: dict[str, Any]
    bank: dict[str, Any] | None
    weights: dict[str, dict[str, Any]]
    optimizers: dict[str, Any]
    versions: dict[str, int]
    rng: dict[str, Any]
    active: str


def _json_file(path: Path, required: bool = True) -> Any:
    """The parsed JSON of ``path`` (None when absent and not ``required``)."""
    if not path.is_file():
        if required:
            raise CheckpointError(path, "missing")
        return None
    try:
        return json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, ValueError) as exc:  # decode, JSON and integer-size errors alike
        raise CheckpointError(path, f"unreadable ({type(exc).__name__}: {exc})") from None


def _field(doc: dict[str, Any], name: str, kind: type, path: Path) -> Any:
    value = doc.get(name)
    if isinstance(value, bool) or not isinstance(value, kind):
        raise CheckpointError(path, f"field {name!r} is missing or not a {kind.__name__}")
    return value


def _stage(folder: Path, model: AdapterModel, trainer: GRPOTrainer) -> _Staged:
    """Read and check every file of the checkpoint at ``folder`` against ``model``/``trainer``."""
    if not folder.is_dir():
        raise CheckpointError(folder, "no such checkpoint folder")
    state_file = folder / "state.json"
    doc = _json_file(state_file)
    if not isinstance(doc, dict):
        raise CheckpointError(state_file, "not a JSON object")
    iteration = _field(doc, "iteration", int, state_file)
    state = _field(doc, "state", dict, state_file)
    versions = _field(doc, "versions", dict, state_file)
    rng = _field(doc, "rng", dict, state_file)
    active = doc.get("active", model.active)
    if active not in model.names:
        raise CheckpointError(state_file, f"active adapter {active!r} is not one of {model.names}")
    if set(versions) != set(trainer.versions) or not all(
        isinstance(v, int) and not isinstance(v, bool) for v in versions.values()
    ):
        raise CheckpointError(
            state_file, f"versions {versions} do not match adapters {sorted(trainer.versions)}"
        )
    probe = type(trainer.rng.bit_generator)()
    try:
        probe.state = rng
    except (TypeError, ValueError, KeyError) as exc:
        raise CheckpointError(state_file, f"bad random state ({exc})") from None
    weights = _stage_weights(folder / "adapters", model)
    optimizers = _stage_optimizers(folder / "optimizer.pt", trainer)
    bank = _json_file(folder / "bank.json", required=False)
    if bank is not None and not isinstance(bank, dict):
        raise CheckpointError(folder / "bank.json", "not a JSON object")
    return _Staged(iteration, state, bank, weights, optimizers, versions, rng, active)


def _stage_weights(folder: Path, model: AdapterModel) -> dict[str, dict[str, Any]]:
    """Every adapter's saved tensors, checked against the live adapter's names and shapes."""
    from peft.utils import (  # optional `local` extra (torch), loaded on use
        get_peft_model_state_dict,
        load_peft_weights,
    )

    manifest_file = folder / MANIFEST
    manifest = _json_file(manifest_file)
    if not isinstance(manifest, dict) or list(manifest.get("names", [])) != list(model.names):
        found = manifest.get("names") if isinstance(manifest, dict) else manifest
        raise CheckpointError(manifest_file, f"adapters {found!r} differ from {list(model.names)}")
    settings = asdict(model.settings) | {"target_modules": list(model.settings.target_modules)}
    if manifest.get("settings") != settings:
        raise CheckpointError(
            manifest_file, f"LoRA settings {manifest.get('settings')} differ from {settings}"
        )
    staged = {}
    for name in model.names:
        sub = folder / name if (folder / name).is_dir() else folder
        files = sorted(sub.glob("adapter_model.*"))
        where = files[0] if files else sub / "adapter_model.safetensors"
        if not files:
            raise CheckpointError(where, f"missing (adapter {name!r})")
        try:
            weights = load_peft_weights(str(sub), device="cpu")
        except Exception as exc:  # safetensors, torch and OS errors alike: an unreadable file
            raise CheckpointError(where, f"unreadable ({type(exc).__name__}: {exc})") from None
        expected = get_peft_model_state_dict(model.peft, adapter_name=name)
        if set(weights) != set(expected):
            missing = sorted(set(expected) - set(weights))[:3]
            extra = sorted(set(weights) - set(expected))[:3]
            raise CheckpointError(where, f"tensors differ (missing {missing}, unexpected {extra})")
        for key, tensor in weights.items():
            if tuple(tensor.shape) != tuple(expected[key].shape):
                raise CheckpointError(
                    where,
                    f"{key} has shape {tuple(tensor.shape)}, not {tuple(expected[key].shape)}",
                )
            if not tensor.is_floating_point() or not bool(tensor.isfinite().all()):
                raise CheckpointError(where, f"{key} holds non-finite or non-float values")
        staged[name] = weights
    return staged


def _stage_optimizers(path: Path, trainer: GRPOTrainer) -> dict[str, Any]:
    """The optimiser states, each loaded into a scratch copy of its optimiser to check it."""
    import torch  # optional `local` extra (torch), loaded on use

    if not path.is_file():
        raise CheckpointError(path, "missing")
    try:
        states = torch.load(path, weights_only=True)
    except Exception as exc:  # pickle, zip and OS errors alike: an unreadable file
        raise CheckpointError(path, f"unreadable ({type(exc).__name__}: {exc})") from None
    if not isinstance(states, dict) or set(states) != set(trainer.optimizers):
        found = sorted(states) if isinstance(states, dict) else type(states).__name__
        raise CheckpointError(path, f"optimisers {found} differ from {sorted(trainer.optimizers)}")
    for name, live in trainer.optimizers.items():
        params = [p for group in live.param_groups for p in group["params"]]
        groups = [
            {
                **{k: v for k, v in g.items() if k != "params"},
                "params": [p.detach().clone() for p in g["params"]],
            }
            for g in live.param_groups
        ]
        scratch = type(live)(groups)
        try:
            scratch.load_state_dict(states[name])
        except Exception as exc:  # torch raises ValueError, KeyError or TypeError here
            raise CheckpointError(
                path, f"optimiser {name!r}: {type(exc).__name__}: {exc}"
            ) from None
        for index, slot in states[name].get("state", {}).items():
            param = params[int(index)] if int(index) < len(params) else None
            for key, value in slot.items():
                if param is None or (
                    torch.is_tensor(value) and value.ndim and value.shape != param.shape
                ):
                    raise CheckpointError(
                        path, f"optimiser {name!r}: state {index}.{key} does not fit its parameter"
                    )
    return states


def _snapshot(model: AdapterModel, trainer: GRPOTrainer) -> _Staged:
    """The live weights and trainer state, to put back should applying fail after all."""
    from peft.utils import get_peft_model_state_dict  # optional `local` extra, loaded on use

    full = trainer.state_dict()
    weights = {
        name: {
            k: v.detach().clone()
            for k, v in get_peft_model_state_dict(model.peft, adapter_name=name).items()
        }
        for name in model.names
    }
    optimizers = copy.deepcopy(full["optimizers"])
    return _Staged(
        0,
        {},
        None,
        weights,
        optimizers,
        dict(full["versions"]),
        copy.deepcopy(full["rng"]),
        model.active,
    )


def _apply(staged: _Staged, model: AdapterModel, trainer: GRPOTrainer) -> None:
    from peft.utils import set_peft_model_state_dict  # optional `local` extra, loaded on use

    for name, weights in staged.weights.items():
        set_peft_model_state_dict(model.peft, weights, adapter_name=name)
    trainer.load_state_dict(
        {"optimizers": staged.optimizers, "versions": staged.versions, "rng": staged.rng}
    )
    model.activate(staged.active)
