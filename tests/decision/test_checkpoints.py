"""Agent checkpoints: written atomically, verified file by file, refused when they do not fit."""

import json
from pathlib import Path

import pytest

from cosplay_agents.decision.checkpoints import (
    CHECKPOINT_FILE,
    CheckpointError,
    checkpoint_path,
    load_checkpoint,
    packaged_checkpoints,
    write_checkpoint,
)
from cosplay_agents.decision.factory import (
    CosplayOptionError,
    check_cosplay_options,
    cosplay_games,
)


def _adapter(folder: Path) -> Path:
    """A stand-in adapter folder (the loader checks files, not tensors)."""
    folder.mkdir(parents=True)
    (folder / "adapter_config.json").write_text('{"base_model_name_or_path": "/cache/x", "r": 4}')
    (folder / "adapter_model.safetensors").write_bytes(bytes(range(256)) * 4)
    return folder


def _write(tmp_path: Path, **changes) -> Path:
    tmp_path.mkdir(parents=True, exist_ok=True)
    bank = tmp_path / "bank-src.json"
    bank.write_text('{"skills": []}')
    fields = {
        "game": "Tetris",
        "base_model": "smollm2",
        "adapters": {"action_taking": _adapter(tmp_path / "src" / "action_taking")},
        "agent_options": {
            "decide": "option",
            "readout": "line",
            "skills": "none",
            "temperature": 0.0,
        },
        "backend_options": {"dtype": "bfloat16"},
        "provenance": {"command": "python -m benchmarks.learning.episodes", "seeds": [1, 2]},
        "bank": bank,
    }
    write_checkpoint(tmp_path / "ck", **(fields | changes))
    return tmp_path / "ck"


def test_round_trip_keeps_every_field_and_file(tmp_path):
    folder = _write(tmp_path)
    checkpoint = load_checkpoint(folder, game="tetris", llm="smollm2")
    assert checkpoint.game == "tetris" and checkpoint.base_model == "smollm2"
    assert checkpoint.adapters == {"action_taking": folder / "adapters" / "action_taking"}
    assert (checkpoint.adapters["action_taking"] / "adapter_model.safetensors").read_bytes() == (
        bytes(range(256)) * 4
    )
    assert checkpoint.bank == folder / "bank.json"
    assert checkpoint.agent_options == {
        "decide": "option",
        "readout": "line",
        "skills": "none",
        "temperature": 0.0,
    }
    assert checkpoint.backend_options == {"dtype": "bfloat16"}
    assert checkpoint.provenance["seeds"] == [1, 2]
    config = json.loads((checkpoint.adapters["action_taking"] / "adapter_config.json").read_text())
    assert config == {"base_model_name_or_path": "smollm2", "r": 4}  # no training machine path
    meta = json.loads((folder / CHECKPOINT_FILE).read_text())
    assert sorted(meta["files"]) == [
        "adapters/action_taking/adapter_config.json",
        "adapters/action_taking/adapter_model.safetensors",
        "bank.json",
        "provenance.json",
    ]


def test_rewriting_replaces_the_old_checkpoint_whole(tmp_path):
    folder = _write(tmp_path)
    (tmp_path / "src2").mkdir()
    write_checkpoint(
        folder,
        game="2048",
        base_model="smollm2",
        adapters={"action_taking": _adapter(tmp_path / "src2" / "a")},
        agent_options={},
        backend_options={},
        provenance={},
    )
    checkpoint = load_checkpoint(folder)
    assert checkpoint.game == "2048" and checkpoint.bank is None
    assert not (folder / "bank.json").exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_a_corrupt_file_is_refused_naming_it(tmp_path):
    folder = _write(tmp_path)
    weights = folder / "adapters" / "action_taking" / "adapter_model.safetensors"
    data = bytearray(weights.read_bytes())
    data[100] ^= 0xFF
    weights.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="adapter_model.safetensors is corrupt"):
        load_checkpoint(folder)


def test_missing_unlisted_and_unreadable_files_are_refused(tmp_path):
    folder = _write(tmp_path)
    (folder / "bank.json").unlink()
    with pytest.raises(CheckpointError, match="bank.json is missing"):
        load_checkpoint(folder)
    folder = _write(tmp_path / "b")
    (folder / "extra.bin").write_bytes(b"x")
    with pytest.raises(CheckpointError, match="files not in checkpoint.json: extra.bin"):
        load_checkpoint(folder)
    folder = _write(tmp_path / "c")
    (folder / CHECKPOINT_FILE).write_text("{not json")
    with pytest.raises(CheckpointError, match="unreadable"):
        load_checkpoint(folder)
    (folder / CHECKPOINT_FILE).write_text('{"format": 9}')
    with pytest.raises(CheckpointError, match="format must be 1, got 9"):
        load_checkpoint(folder)
    (folder / CHECKPOINT_FILE).unlink()
    with pytest.raises(CheckpointError, match="not a checkpoint"):
        load_checkpoint(folder)


def test_another_game_or_base_model_is_refused(tmp_path):
    folder = _write(tmp_path)
    with pytest.raises(CheckpointError, match="plays tetris, not 2048"):
        load_checkpoint(folder, game="2048")
    with pytest.raises(CheckpointError, match="adapters of 'smollm2'; it cannot run on llm 'fake'"):
        load_checkpoint(folder, llm="fake")


def test_a_name_that_is_neither_packaged_nor_a_folder_lists_the_packaged(tmp_path):
    with pytest.raises(CheckpointError, match=r"neither a packaged checkpoint \(packaged: "):
        checkpoint_path(str(tmp_path / "nowhere"))
    for name in packaged_checkpoints():
        assert checkpoint_path(name).name == name


def test_agent_options_check_the_checkpoint_before_any_episode(tmp_path):
    folder = _write(tmp_path)
    options = {"llm": "smollm2", "checkpoint": str(folder)}
    check_cosplay_options(options)
    assert cosplay_games(options) == ("tetris",)
    assert cosplay_games({"llm": "smollm2"}) is None
    with pytest.raises(CosplayOptionError, match="trained with decide = 'option', not 'reply'"):
        check_cosplay_options({**options, "decide": "reply"})
    with pytest.raises(CosplayOptionError, match="trained with readout = 'line', not 'letter'"):
        check_cosplay_options({**options, "readout": "letter"})
    with pytest.raises(CosplayOptionError, match=r"readout: must be one of \['letter', 'line'\]"):
        check_cosplay_options({"llm": "smollm2", "readout": "column"})
    with pytest.raises(CosplayOptionError, match="checkpoint: .* cannot run on llm 'fake'"):
        check_cosplay_options({**options, "llm": "fake"})
    (folder / "provenance.json").write_text("{}")
    with pytest.raises(CosplayOptionError, match="provenance.json is corrupt"):
        check_cosplay_options(options)


def test_a_checkpoint_given_by_flag_replaces_the_entrys_own_agent_options(tmp_path):
    from cosplay_agents.harness.suite.overrides import merge_options

    folder = _write(tmp_path)
    entry = {"llm": "smollm2", "decide": "reply", "skills": "bank", "top_k": 2, "history": 3}
    merged = merge_options("cosplay", entry, {"checkpoint": str(folder)}, "", "cosplay")
    assert merged == {"llm": "smollm2", "history": 3, "checkpoint": str(folder)}
