"""Helpers shared by the training tests that compare whole runs."""

from __future__ import annotations

from typing import Any


def clock_free(value: Any) -> Any:
    """``value`` without its wall-clock fields (step timings), which no rerun reproduces."""
    if isinstance(value, dict):
        return {k: clock_free(v) for k, v in value.items() if k != "seconds"}
    if isinstance(value, list):
        return [clock_free(v) for v in value]
    return value
