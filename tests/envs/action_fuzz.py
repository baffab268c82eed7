"""Seeded adversarial text actions for the two text games (the fuzz test and the figures).

Avalon and Diplomacy take free text from an LLM. Whatever it sends (noise, 5,000-digit
numbers, other scripts, 100,000 characters, a legal action with debris, nothing) ``step``
must accept: the env normalises the text or plays its documented default, and never raises.
"""

from __future__ import annotations

import random
import string
import time
from typing import Any

PREFIXES = ("propose ", "vote ", "assassinate ", "A PAR - ", "F BRE S ", "say ", "")


def action(rng: random.Random, legal: list[str]) -> str:
    """One hostile action string (sometimes built from a legal one)."""
    kind = rng.randrange(8)
    if kind == 0:
        return "".join(rng.choice(string.printable) for _ in range(rng.randrange(200)))
    if kind == 1:
        return rng.choice(PREFIXES) + "9" * rng.choice((5, 400, 5000))
    if kind == 2:
        return "".join(chr(rng.randrange(0x80, 0x3000)) for _ in range(rng.randrange(1, 50)))
    if kind == 3 and legal:
        return rng.choice(legal) + rng.choice(("", " ", "\x00", "!!", " " * 100))
    if kind == 4:
        return rng.choice(("-1", "1e309", "nan", "0x10", "\uff11\uff12", "\u00b2", "\u0663")) * 2
    if kind == 5:
        return "x" * rng.choice((10_000, 100_000))
    if kind == 6 and legal:
        return rng.choice(legal).upper()
    return rng.choice(legal) if legal else ""


def run(make_env: Any, tries: int, seed: int = 0) -> dict[str, Any]:
    """Step a fresh AEC env with ``tries`` hostile actions; count what raised."""
    rng = random.Random(seed)
    env = make_env()
    env.reset(seed=seed)
    failures: list[str] = []
    done = 0
    started = time.perf_counter()
    while done < tries:
        if not env.agents:
            env.reset(seed=rng.randrange(10**6))
            continue
        _, _, terminated, truncated, info = env.last()
        if terminated or truncated:
            env.step(None)
            continue
        legal = [str(a) for a in (info.get("valid_actions") or info.get("legal_orders") or [])]
        text = action(rng, legal[:50])
        done += 1
        try:
            env.step(text)
        except Exception as exc:  # what the fuzz looks for: any raise from step
            failures.append(f"{type(exc).__name__}: {str(exc)[:200]} <- {text[:60]!r}")
            env.reset(seed=rng.randrange(10**6))
    seconds = round(time.perf_counter() - started, 2)
    return {"tries": done, "failures": failures, "seconds": seconds}
