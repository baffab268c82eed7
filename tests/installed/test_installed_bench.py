"""``cosplay bench`` and ``cosplay report`` from an installed wheel, outside the checkout."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]


def test_wheel_ships_the_presets(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    presets = {
        f"cosplay_agents/harness/suite/presets/{p}.toml" for p in ("smoke", "default", "paper")
    }
    assert presets <= names


def test_wheel_ships_the_trained_checkpoints_and_they_load_by_name(wheel, run_installed):
    names = set(zipfile.ZipFile(wheel).namelist())
    for game in ("2048", "tetris"):
        folder = f"cosplay_agents/checkpoints/{game}"
        assert {f"{folder}/checkpoint.json", f"{folder}/provenance.json",
                f"{folder}/adapters/action_taking/adapter_model.safetensors",
                f"{folder}/adapters/action_taking/adapter_config.json"} <= names  # fmt: skip
    # load_checkpoint verifies every file's SHA-256: the wheel's copy is the one trained.
    code = (
        "from cosplay_agents.decision.checkpoints import load_checkpoint, packaged_checkpoints;"
        "print(packaged_checkpoints());"
        "[print(c.game, c.agent_options['readout'], c.path.parent.name) for c in"
        " (load_checkpoint(g, game=g, llm='smollm2') for g in ('2048', 'tetris'))]"
    )
    proc = run_installed(["python", "-c", code])
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == [
        "['2048', 'tetris']",
        "2048 line checkpoints",
        "tetris line checkpoints",
    ]


def test_installed_package_is_the_wheel_not_the_checkout(run_installed):
    proc = run_installed(["python", "-c", "import cosplay_agents; print(cosplay_agents.__file__)"])
    assert proc.returncode == 0, proc.stderr
    assert ROOT not in Path(proc.stdout.strip()).parents


def test_bench_smoke_and_report_from_the_installed_wheel(run_installed, tmp_path):
    run = tmp_path / "run"
    proc = run_installed(["cosplay", "bench", "--suite", "smoke", "--agents", "random",
                          "--games", "2048", "--episodes", "1", "--max-steps", "5",
                          "--run-dir", str(run), "--quiet"])  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "| random |" in proc.stdout
    (record,) = (run / "records").glob("*.json")
    assert json.loads(record.read_text())["episode_id"] == "smoke--random--2048--player--s0"
    proc = run_installed(["cosplay", "report", str(run), "--no-plots"])
    assert proc.returncode == 0, proc.stderr
    assert (run / "report" / "main.md").is_file()


def test_unknown_preset_lists_the_packaged_presets(run_installed):
    proc = run_installed(["cosplay", "bench", "--suite", "nope"])
    assert proc.returncode == 2
    assert "presets: ['default', 'paper', 'smoke']" in proc.stderr
