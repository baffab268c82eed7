"""The one place cosplay touches gym-super-mario-bros' private state.

A Mario snapshot must restore the package's own reward trackers (its ``SuperMarioBrosEnv``
keeps the last time, x position, score, coins and status to compute the next step's reward
parts), and the package has no public API for them. So they are read and written here only,
by name, and a release that renames or drops one fails with one message naming the attribute
and the version, instead of an ``AttributeError`` deep inside ``snapshot()``.
``tests/envs/test_private_adapters.py`` checks them against the installed package.
"""

from __future__ import annotations

from collections.abc import Mapping
from importlib import metadata
from typing import Any

__all__ = ["PACKAGE_TRACKERS", "PrivateAPIChanged", "read_trackers", "write_trackers"]

#: ``SuperMarioBrosEnv`` attributes a snapshot carries (gym-super-mario-bros 9.1).
PACKAGE_TRACKERS = (
    "_time_last",
    "_x_position_max",
    "_score_last",
    "_coins_last",
    "_status_last",
    "_completion_rewarded",
)


class PrivateAPIChanged(RuntimeError):
    """A dependency's private attribute that cosplay relies on is gone."""


def _missing(nes: Any, name: str) -> PrivateAPIChanged:
    try:
        version = metadata.version("gym-super-mario-bros")
    except metadata.PackageNotFoundError:
        version = "unknown"
    return PrivateAPIChanged(
        f"gym-super-mario-bros {version}: {type(nes).__name__} has no attribute {name!r}, "
        "which Mario snapshots save and restore; this release changed its private reward "
        "state (tested with 9.1.0: pin it, or update cosplay_envs/mario/package.py)"
    )


def read_trackers(nes: Any) -> dict[str, Any]:
    """The package's reward trackers of emulator ``nes``, by name."""
    out = {}
    for name in PACKAGE_TRACKERS:
        if not hasattr(nes, name):
            raise _missing(nes, name)
        out[name] = getattr(nes, name)
    return out


def write_trackers(nes: Any, values: Mapping[str, Any]) -> None:
    """Put saved trackers back into ``nes`` (only the names read by :func:`read_trackers`)."""
    for name in values:
        if name not in PACKAGE_TRACKERS or not hasattr(nes, name):
            raise _missing(nes, name)
    for name, value in values.items():
        setattr(nes, name, value)
