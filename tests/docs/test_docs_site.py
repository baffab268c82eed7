"""The documentation site builds with ``--strict`` (a broken link or docstring fails it)."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.slow


def test_mkdocs_build_strict(tmp_path):
    pytest.importorskip("mkdocstrings", reason="the docs extra is not installed")
    site = tmp_path / "site"
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-q",
         "-f", str(ROOT / "mkdocs.yml"), "-d", str(site)],
        capture_output=True, text=True, timeout=300, cwd=tmp_path,
        env={"PATH": "/usr/bin:/bin", "NO_MKDOCS_2_WARNING": "1"},
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    api = (site / "api" / "harness" / "index.html").read_text(encoding="utf-8")
    assert "cosplay_agents.harness.report.stats.summarize" in api  # generated from the docstrings
    assert (site / "add-a-game" / "index.html").is_file()
    assert (site / "envs" / "2048" / "index.html").is_file()
