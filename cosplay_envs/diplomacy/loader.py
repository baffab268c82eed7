"""Loading the optional Diplomacy engine (the ``diplomacy`` package, AGPLv3).

Kept out of :mod:`cosplay_envs.diplomacy.env` so that the adapter stays about the turn
structure; ``load_engine`` is still importable from there and from ``diplomacy_v0``.
"""

from __future__ import annotations

import importlib
import warnings
from typing import Any

from gymnasium.error import DependencyNotInstalled

__all__ = ["load_engine"]

_INSTALL_HINT = (
    'the Diplomacy env needs the optional engine: pip install "cosplay[diplomacy]" '
    "(the `diplomacy` package, licensed AGPLv3)"
)


def load_engine() -> Any:
    """Import the engine, hiding the warnings its import raises on new Pythons.

    ``diplomacy.utils.common`` calls the deprecated ``datetime.utcfromtimestamp`` at import
    and the convoy-path cache is opened without being closed; neither is ours to fix, and
    users asked for warnings-as-errors should not fail on them.
    """
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            warnings.simplefilter("ignore", ResourceWarning)
            return importlib.import_module("diplomacy")
    except ImportError as exc:  # tested by hiding the module (test_missing_engine_...)
        raise DependencyNotInstalled(_INSTALL_HINT) from exc
