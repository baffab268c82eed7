"""Bank corruption fuzz: any damaged bank file loads or is one ``BankFormatError``.

Seeded mutations of a real bank: bytes truncated or flipped, fields dropped, unknown keys
added, values anywhere in the tree replaced by hostile ones. ``SkillBank.load`` must either
return a bank that then saves and measures, or raise :class:`BankFormatError`; anything else
is a failure (counted in ``docs/reliability.md``).
"""

from __future__ import annotations

import copy
import json
import random
from pathlib import Path
from typing import Any

from test_skill_bank import inst, skill_with

from cosplay_agents.skills import BankFormatError, SkillBank
from cosplay_agents.skills.stats import reusability

#: ``"HUGE"`` is written as a 5,000-digit integer literal (``json.dumps`` refuses to print one).
HOSTILE: tuple[Any, ...] = (None, True, -1, 0, 1.5, "HUGE", "", "x" * 3000, [], {}, [[]], "\xff")


def _bank() -> dict[str, Any]:
    bank = SkillBank(game="2048", updates=1)
    skill_with(bank, [inst("e1", 0, ["x"]), inst("e2", 3, ["x"], ["y"])], add=["x"])
    bank.buffer = [inst("e3", 0, ["q"])]
    bank.log("materialise", ("s",), "test", support=2)
    return bank.to_dict()


def _nodes(tree: Any, path: tuple = ()) -> list[tuple]:
    out = [path] if path else []
    if isinstance(tree, dict):
        for key, value in tree.items():
            out += _nodes(value, (*path, key))
    elif isinstance(tree, list):
        for i, value in enumerate(tree[:3]):
            out += _nodes(value, (*path, i))
    return out


def _mutated(base: dict[str, Any], rng: random.Random) -> bytes:
    kind = rng.randrange(5)
    text = json.dumps(base).encode()
    if kind == 0:
        return text[: rng.randrange(len(text))]
    if kind == 1:
        i = rng.randrange(len(text))
        return text[:i] + bytes([rng.randrange(256)]) + text[i + 1 :]
    data = copy.deepcopy(base)
    path = rng.choice(_nodes(data))
    parent = data
    for step in path[:-1]:
        parent = parent[step]
    if kind == 2 and isinstance(parent, dict):
        del parent[path[-1]]
    elif kind == 3 and isinstance(parent, dict):
        parent[f"{path[-1]}_x"] = 1
    else:
        parent[path[-1]] = rng.choice(HOSTILE)
    return json.dumps(data).encode().replace(b'"HUGE"', b"9" * 5000)


def fuzz(tmp_path: Path, tries: int, seed: int = 0) -> dict[str, Any]:
    rng = random.Random(seed)
    base = _bank()
    counts: dict[str, Any] = {"tries": 0, "loaded": 0, "refused": 0, "failures": []}
    path = tmp_path / "bank.json"
    for _ in range(tries):
        path.write_bytes(_mutated(base, rng))
        counts["tries"] += 1
        try:
            bank = SkillBank.load(path)
            reusability(bank)
            bank.save(tmp_path / "again.json")
        except BankFormatError:
            counts["refused"] += 1
        except Exception as exc:  # what the fuzz looks for
            counts["failures"].append(f"{type(exc).__name__}: {str(exc)[:200]}")
        else:
            counts["loaded"] += 1
    return counts


def test_corrupt_banks_load_or_are_refused(tmp_path: Path) -> None:
    counts = fuzz(tmp_path, tries=400)
    assert counts["failures"] == [], "\n".join(counts["failures"][:5])
    assert counts["tries"] == 400 and counts["refused"] > 100
