"""A damaged checkpoint is one clear error naming the file, and the live run is untouched.

Seven corruptions of a real checkpoint, each of a different file or field; for each, loading
raises :class:`CheckpointError` whose message names the damaged file, and the live adapter
weights, optimiser states, versions and random stream are bit-identical to before.
"""

from __future__ import annotations

import json
import pickle
from collections.abc import Callable
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("peft")

from grpo_toy import build, digest, step_once  # noqa: E402

from cosplay_agents.training.optim.checkpoint import (  # noqa: E402
    CheckpointError,
    load_checkpoint,
    save_checkpoint,
)

pytestmark = pytest.mark.local


def _state(folder: Path) -> dict:
    return json.loads((folder / "state.json").read_text())


def _set_state(folder: Path, change: Callable[[dict], None]) -> None:
    doc = _state(folder)
    change(doc)
    (folder / "state.json").write_text(json.dumps(doc))


def _weights(folder: Path) -> Path:
    return sorted((folder / "adapters").rglob("adapter_model.safetensors"))[0]


def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 2])


def _reshape_a_tensor(folder: Path) -> None:
    from safetensors.torch import load_file, save_file

    path = _weights(folder)
    tensors = load_file(str(path))
    key = sorted(tensors)[0]
    tensors[key] = torch.zeros(3, 3)
    save_file(tensors, str(path))


def _bad_optimizer(folder: Path) -> None:
    states = torch.load(folder / "optimizer.pt", weights_only=True)
    name = sorted(states)[0]
    states[name]["param_groups"] = states[name]["param_groups"] * 2
    torch.save(states, folder / "optimizer.pt")


CORRUPTIONS: dict[str, tuple[Callable[[Path], None], Callable[[Path], Path]]] = {
    "state.json truncated": (lambda f: _truncate(f / "state.json"), lambda f: f / "state.json"),
    "rng missing": (
        lambda f: _set_state(f, lambda d: d.pop("rng")),
        lambda f: f / "state.json",
    ),
    "rng of another generator": (
        lambda f: _set_state(f, lambda d: d["rng"].update(bit_generator="MT19937")),
        lambda f: f / "state.json",
    ),
    "manifest not JSON": (
        lambda f: (f / "adapters" / "cosplay_adapters.json").write_bytes(b"\xff{"),
        lambda f: f / "adapters" / "cosplay_adapters.json",
    ),
    "adapter file truncated": (lambda f: _truncate(_weights(f)), _weights),
    "adapter tensor reshaped": (_reshape_a_tensor, _weights),
    "optimizer.pt garbage": (
        lambda f: (f / "optimizer.pt").write_bytes(
            pickle.dumps("not a state", protocol=2) + b"\x00" * 9
        ),
        lambda f: f / "optimizer.pt",
    ),
    "optimizer groups do not fit": (_bad_optimizer, lambda f: f / "optimizer.pt"),
    "bank.json truncated": (lambda f: _truncate(f / "bank.json"), lambda f: f / "bank.json"),
}


@pytest.fixture(scope="module")
def saved(tmp_path_factory: pytest.TempPathFactory) -> Path:
    am, trainer, prompts, good = build()
    step_once(trainer, prompts, good)
    root = tmp_path_factory.mktemp("ck")
    return save_checkpoint(root, 1, am, trainer, state={"best": 1.0}, bank={"skills": [1] * 50})


@pytest.fixture(scope="module")
def live():
    """A second run, one step further: the run a bad checkpoint must leave alone."""
    am, trainer, prompts, good = build(seed=1)
    step_once(trainer, prompts, good)
    return am, trainer


def _fingerprint(am, trainer) -> tuple:
    state = trainer.state_dict()
    optim = {
        name: [
            (k, tuple(v.tolist()) if torch.is_tensor(v) and v.ndim else repr(v))
            for slot in s["state"].values()
            for k, v in sorted(slot.items())
        ]
        for name, s in state["optimizers"].items()
    }
    return digest(am), optim, state["versions"], json.dumps(state["rng"]), am.active


@pytest.mark.parametrize("kind", sorted(CORRUPTIONS))
def test_each_corruption_is_one_clear_error_and_the_run_is_unchanged(saved, live, tmp_path, kind):
    import shutil

    folder = tmp_path / saved.name
    shutil.copytree(saved, folder)
    corrupt, at_fault = CORRUPTIONS[kind]
    corrupt(folder)
    am, trainer = live
    before = _fingerprint(am, trainer)
    with pytest.raises(CheckpointError) as info:
        load_checkpoint(folder, am, trainer)
    assert str(info.value).startswith(f"checkpoint file {at_fault(folder)}: "), str(info.value)
    assert info.value.path == at_fault(folder)
    assert _fingerprint(am, trainer) == before


def test_a_good_checkpoint_still_loads(saved, live):
    am, trainer = live
    ck = load_checkpoint(saved, am, trainer)
    assert (ck.iteration, ck.state) == (1, {"best": 1.0})
    am0, trainer0, _, _ = build()
    load_checkpoint(saved, am0, trainer0)
    assert _fingerprint(am, trainer) == _fingerprint(am0, trainer0)
