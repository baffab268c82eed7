"""Seeds: derived per use from stable parts, and read from the command line in one syntax.

Every random stream in cosplay belongs to the object that uses it and is seeded from numbers
the user gave (never a clock). Two helpers keep that uniform across the harness, training and
the CLI: :func:`derive_seed` turns a tuple of parts (episode seed, seat, game...) into a seed
that is the same in every process (unlike ``hash``), and :func:`parse_seeds` reads the one
seed-list syntax every command accepts.
"""

from __future__ import annotations

import argparse
import hashlib

__all__ = ["SEED_SYNTAX", "derive_seed", "parse_seeds", "seeds_argument"]

#: What :func:`parse_seeds` accepts, for help texts and error messages.
SEED_SYNTAX = "comma-separated non-negative integers and inclusive ranges, e.g. 0-15 or 3,5,8"


def derive_seed(*parts: object) -> int:
    """A 31-bit seed derived from ``parts`` (stable across processes, unlike ``hash``).

    Used for policy seeds (episode seed + seat), so two seats of one game and one seat of two
    games never share a random stream.
    """
    digest = hashlib.sha256("\x1f".join(str(p) for p in parts).encode()).digest()
    return int.from_bytes(digest[:4], "big") & 0x7FFFFFFF


def parse_seeds(text: str) -> list[int]:
    """Read a seed list such as ``"0-3,7"`` (-> ``[0, 1, 2, 3, 7]``), in the order given.

    Raises:
        ValueError: an empty list, a part that is not an integer or range, a negative seed or
            a range whose end is below its start; the message names the part and the syntax.
    """
    seeds: list[int] = []
    for raw in str(text).split(","):
        part = raw.strip()
        lo, dash, hi = part.partition("-")
        try:
            first = int(lo)
            last = int(hi) if dash else first
        except ValueError:
            raise ValueError(f"bad seed {part!r} in {text!r}; seeds are {SEED_SYNTAX}") from None
        if first < 0 or last < first:
            raise ValueError(f"bad seed range {part!r} in {text!r}; seeds are {SEED_SYNTAX}")
        seeds += range(first, last + 1)
    return seeds


def seeds_argument(text: str) -> tuple[int, ...]:
    """:func:`parse_seeds` as an argparse ``type=``: a bad list is a usage error, not a crash."""
    try:
        return tuple(parse_seeds(text))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
