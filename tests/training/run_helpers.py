"""Helpers shared by the training tests: whole-run comparison, the coevolve parser."""

from __future__ import annotations

import argparse
from typing import Any


def clock_free(value: Any) -> Any:
    """``value`` without its wall-clock fields (step timings), which no rerun reproduces."""
    if isinstance(value, dict):
        return {k: clock_free(v) for k, v in value.items() if k != "seconds"}
    if isinstance(value, list):
        return [clock_free(v) for v in value]
    return value


def coevolve_parser() -> argparse.ArgumentParser:
    """The ``cosplay coevolve`` argument parser, alone (no subcommands)."""
    from cosplay_agents.training.cli import configure_coevolve_parser

    parser = argparse.ArgumentParser()
    configure_coevolve_parser(parser)
    return parser
