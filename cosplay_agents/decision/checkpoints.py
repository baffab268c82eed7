"""Trained decision agents by name: the checkpoints the package ships and the files they hold.

A checkpoint is one folder that makes a trained agent playable again with nothing else:

* ``checkpoint.json``: the game, the base model (a backend spec, ``smollm2``), the adapters
  (name -> subfolder), the skill bank file (or none), the agent and backend options the agent
  was trained and measured with (``decide = "option"``, ``dtype = "bfloat16"``), and the
  SHA-256 of every other file in the folder;
* ``adapters/<name>/``: the PEFT LoRA adapters (safetensors);
* ``bank.json``: the skill bank, where the agent has one;
* ``provenance.json``: how it was made: the command, the seeds, the package versions and the
  scores it measured (read by people; checksummed like the rest).

:func:`load_checkpoint` checks all of it before an episode starts, and refuses a checkpoint
whose files are missing, changed or unlisted, whose game is not the one being played, or whose
base model is not the ``llm`` asked for, with a :class:`CheckpointError` naming the file or
field. A name (``"tetris"``) is a folder under the package's ``checkpoints/``; anything else is
a path. :func:`write_checkpoint` is how training makes one, atomically.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cosplay_agents.core.atomic import atomic_directory
from cosplay_envs.catalog import resolve_game

__all__ = [
    "AGENT_KEYS",
    "CHECKPOINT_FILE",
    "PACKAGED_DIR",
    "AgentCheckpoint",
    "CheckpointError",
    "checkpoint_path",
    "load_checkpoint",
    "packaged_checkpoints",
    "write_checkpoint",
]

#: The file that describes a checkpoint (written last, so a folder without it is incomplete).
CHECKPOINT_FILE = "checkpoint.json"
#: Where the checkpoints the package ships live (found by name).
PACKAGED_DIR = Path(__file__).resolve().parent.parent / "checkpoints"
#: The layout version of ``checkpoint.json`` this module reads and writes.
FORMAT = 1
#: The options a checkpoint may fix for the agent (its other options stay the caller's).
AGENT_KEYS = (
    "decide",
    "readout",
    "skills",
    "intention",
    "temperature",
    "top_k",
    "use_adapters",
)


class CheckpointError(ValueError):
    """A checkpoint is missing, corrupt or does not fit the run; the message says which part."""


@dataclass(frozen=True)
class AgentCheckpoint:
    """A verified checkpoint: everything needed to build its agent.

    Attributes:
        path: the folder.
        game: the game key it was trained on.
        base_model: the backend spec of the model its adapters belong to (``smollm2``).
        adapters: adapter name -> its folder (PEFT layout).
        bank: the skill bank file, or None.
        agent_options: :class:`~cosplay_agents.decision.agent.SkillAgent` keywords it fixes.
        backend_options: the local backend's keywords it was measured with (``dtype``).
        provenance: the content of ``provenance.json``.
    """

    path: Path
    game: str
    base_model: str
    adapters: Mapping[str, Path]
    bank: Path | None
    agent_options: Mapping[str, Any]
    backend_options: Mapping[str, Any]
    provenance: Mapping[str, Any]


def packaged_checkpoints() -> list[str]:
    """The names of the checkpoints this package ships."""
    if not PACKAGED_DIR.is_dir():
        return []
    return sorted(p.name for p in PACKAGED_DIR.iterdir() if (p / CHECKPOINT_FILE).is_file())


def checkpoint_path(spec: str | os.PathLike[str]) -> Path:
    """The folder of a checkpoint name (packaged) or path.

    Raises:
        CheckpointError: neither a packaged name nor an existing folder.
    """
    text = os.fspath(spec)
    if text in packaged_checkpoints():
        return PACKAGED_DIR / text
    folder = Path(text)
    if folder.is_dir():
        return folder
    names = ", ".join(packaged_checkpoints()) or "none"
    raise CheckpointError(
        f"checkpoint {text!r} is neither a packaged checkpoint (packaged: {names}) nor a folder"
    )


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _files(folder: Path) -> list[str]:
    """Every file under ``folder`` but the description, as sorted POSIX relative paths."""
    return sorted(
        p.relative_to(folder).as_posix()
        for p in folder.rglob("*")
        if p.is_file() and p.name != CHECKPOINT_FILE
    )


def _field(meta: Mapping[str, Any], key: str, kind: type, where: Path) -> Any:
    value = meta.get(key)
    if not isinstance(value, kind):
        raise CheckpointError(f"{where}: field {key!r} must be a {kind.__name__}, got {value!r}")
    return value


def load_checkpoint(
    spec: str | os.PathLike[str], *, game: str | None = None, llm: str | None = None
) -> AgentCheckpoint:
    """Read and verify a checkpoint; ``game`` and ``llm``, when given, must be its own.

    Every file is hashed (a few MB: milliseconds), so a truncated or edited adapter is caught
    here and not as a wrong score hours later.

    Raises:
        CheckpointError: what is wrong, naming the file or field.
    """
    folder = checkpoint_path(spec)
    where = folder / CHECKPOINT_FILE
    try:
        meta = json.loads(where.read_text())
    except FileNotFoundError:
        raise CheckpointError(f"{folder}: no {CHECKPOINT_FILE} (not a checkpoint)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{where}: unreadable ({exc})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        found = meta.get("format") if isinstance(meta, dict) else meta
        raise CheckpointError(f"{where}: format must be {FORMAT}, got {found!r}")
    files = _field(meta, "files", dict, where)
    on_disk = _files(folder)
    unlisted = sorted(set(on_disk) - set(files))
    if unlisted:
        raise CheckpointError(f"{folder}: files not in {CHECKPOINT_FILE}: {', '.join(unlisted)}")
    for name, expected in sorted(files.items()):
        path = folder / name
        if not path.is_file():
            raise CheckpointError(f"{folder}: {name} is missing")
        if _sha256(path) != expected:
            raise CheckpointError(f"{folder}: {name} is corrupt (its SHA-256 does not match)")
    own_game = resolve_game(_field(meta, "game", str, where)).key
    if game is not None and resolve_game(game).key != own_game:
        raise CheckpointError(f"checkpoint {folder.name!r} plays {own_game}, not {game}")
    base = _field(meta, "base_model", str, where)
    if llm is not None and llm != base:
        raise CheckpointError(
            f"checkpoint {folder.name!r} holds adapters of {base!r}; it cannot run on llm {llm!r}"
        )
    adapters = _field(meta, "adapters", dict, where)
    for name, sub in adapters.items():
        if not (folder / sub).is_dir():
            raise CheckpointError(f"{folder}: adapter {name!r} has no folder {sub!r}")
    agent = _field(meta, "agent_options", dict, where)
    unknown = sorted(set(agent) - set(AGENT_KEYS))
    if unknown:
        raise CheckpointError(
            f"{where}: agent_options {unknown} not accepted (accepted: {', '.join(AGENT_KEYS)})"
        )
    bank = meta.get("bank")
    provenance_file = folder / "provenance.json"
    return AgentCheckpoint(
        path=folder,
        game=own_game,
        base_model=base,
        adapters={name: folder / sub for name, sub in adapters.items()},
        bank=folder / bank if isinstance(bank, str) else None,
        agent_options=dict(agent),
        backend_options=dict(_field(meta, "backend_options", dict, where)),
        provenance=json.loads(provenance_file.read_text()) if provenance_file.is_file() else {},
    )


def _name_the_base(config: Path, base_model: str) -> None:
    """Replace the training machine's base-model folder in a PEFT config by the base's spec.

    PEFT records where the base model was loaded from (a cache path of the machine that
    trained); a shipped checkpoint names its base by spec instead (``checkpoint.json``'s
    ``base_model``), and the path would only leak that machine's layout. Loading reads the
    base from the backend, never from this field.
    """
    if config.is_file():
        data = json.loads(config.read_text())
        data["base_model_name_or_path"] = base_model
        config.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")


def write_checkpoint(
    folder: str | os.PathLike[str],
    *,
    game: str,
    base_model: str,
    adapters: Mapping[str, str | os.PathLike[str]],
    agent_options: Mapping[str, Any],
    backend_options: Mapping[str, Any],
    provenance: Mapping[str, Any],
    bank: str | os.PathLike[str] | None = None,
) -> AgentCheckpoint:
    """Copy the adapters (and bank) into a new checkpoint folder, atomically, and verify it.

    ``adapters`` maps each adapter name to a PEFT adapter folder (what
    :meth:`~cosplay_agents.training.optim.adapters.AdapterModel.save` writes per name).
    A previous checkpoint at ``folder`` is replaced only once the new one is complete.
    """
    unknown = sorted(set(agent_options) - set(AGENT_KEYS))
    if unknown:
        raise CheckpointError(f"agent_options {unknown} not accepted ({', '.join(AGENT_KEYS)})")
    key = resolve_game(game).key
    with atomic_directory(folder) as tmp:
        subfolders = {}
        for name, source in adapters.items():
            target = tmp / "adapters" / name
            shutil.copytree(source, target)
            _name_the_base(target / "adapter_config.json", base_model)
            subfolders[name] = target.relative_to(tmp).as_posix()
        if bank is not None:
            shutil.copyfile(bank, tmp / "bank.json")
        (tmp / "provenance.json").write_text(json.dumps(provenance, indent=1, sort_keys=True))
        meta = {
            "format": FORMAT,
            "game": key,
            "base_model": base_model,
            "adapters": subfolders,
            "bank": "bank.json" if bank is not None else None,
            "agent_options": dict(agent_options),
            "backend_options": dict(backend_options),
            "files": {name: _sha256(tmp / name) for name in _files(tmp)},
        }
        (tmp / CHECKPOINT_FILE).write_text(json.dumps(meta, indent=1, sort_keys=True) + "\n")
    return load_checkpoint(folder)
