"""Helpers of the explorer tests: what is installed, and reading a built site's data files."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

from cosplay_agents.harness.games import GAMES, availability

#: The system Chromium the browser tests drive (``None``: not installed, they skip).
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
#: Whether Super Mario runs here (its extra needs Python >= 3.13), so runs include it.
MARIO = availability(GAMES["mario"]) is None


def read_index(out: Path) -> dict[str, Any]:
    """The index a site's page loads (``cosplayData("index", "index", {...});``)."""
    text = (out / "data" / "index.js").read_text()
    return json.loads(text[text.index("{") : text.rindex(")")])


def read_data(out: Path, kind: str, key: str) -> dict[str, Any]:
    """One lazily loaded data file of a site."""
    text = (out / "data" / kind / f"{key}.js").read_text()
    return json.loads(text[text.index("{") : text.rindex(")")])
