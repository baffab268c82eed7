"""One benchmark configuration per fresh process, so each row's peak RSS is its own.

A process's ``ru_maxrss`` only grows: measured in one process, a second configuration's peak
would include the first's. So the memory benchmarks (``sft_memory.py``,
``choice_sft_speed.py``) re-run their own script with ``--child`` and the row's flags; the
child prints one JSON line, its figures plus its own peak RSS. A script imports this module as
a sibling (``python benchmarks/X.py`` puts ``benchmarks/`` on ``sys.path``).
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
from collections.abc import Callable
from typing import Any


def peak_rss_mb() -> float:
    """This process's peak resident memory so far, in MB (Linux reports ``ru_maxrss`` in KB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def benchmark_parser(description: str, examples_help: str | None = None) -> argparse.ArgumentParser:
    """The flags every fresh-process SFT benchmark takes: the model, the examples, ``--child``.

    ``--examples`` defaults to 8 in both, a minute or so on the embedded SmolLM2-135M.
    """
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument(
        "--model", default="smollm2", help="'smollm2' (embedded), 'tiny' or a folder"
    )
    parser.add_argument("--examples", type=int, default=8, help=examples_help)
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    return parser


def print_child_row(measure: Callable[[], dict[str, Any]]) -> None:
    """In the child: run ``measure``, add the peak RSS and print the JSON line the parent reads."""
    row = measure()
    row["peak_rss_mb"] = peak_rss_mb()
    print(json.dumps(row))


def run_row(script: str, flags: list[str]) -> dict[str, Any]:
    """Run ``script --child FLAGS`` in a fresh Python and return the row it printed.

    A child that fails (killed for memory, most likely) becomes ``{"failed": why}``, so the
    other rows are still measured and printed.
    """
    proc = subprocess.run(
        [sys.executable, script, "--child", *flags], capture_output=True, text=True
    )
    if proc.returncode != 0:
        return {"failed": f"exit {proc.returncode}: {proc.stderr.strip()[-300:]}"}
    return json.loads(proc.stdout.strip().splitlines()[-1])
