"""Reading decisions out of model replies: the one choice matcher and the one JSON reader.

Every caller that turns a reply into a choice (the decision agent's parser, the skill-bank
agent's re-ranking and curator stages, training's bank rewards) uses :func:`match_choice`, and
every caller that wants a JSON object uses :func:`parse_json_object`, so a reply means the
same thing wherever it is read: a reply scores in training exactly as the stage acting on it
reads it.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["match_choice", "parse_json_object"]


def _norm(text: str) -> str:
    return re.sub(r"\s+", " ", re.sub(r"[^\w\s]", " ", text.casefold())).strip()


def match_choice(reply: str, choices: Sequence[str]) -> str | None:
    """Find which of ``choices`` a free-form reply names, or None if it names none clearly.

    Tried in order, the first rule that gives exactly one answer wins:
    a JSON object ``{"choice": ...}`` (what a ``json_schema`` server returns); the reply equal
    to a choice, ignoring case, punctuation and spacing; the reply's first line equal to one;
    a single choice occurring in the reply as whole words (the longest when one contains
    another, e.g. "move left" in "I would move left now"). Numbers are *not* read as indices:
    only the caller knows whether "2" means the second option or the action named "2".
    """
    text = reply.strip()
    if text.startswith("{"):
        try:
            value = json.loads(text)
        except ValueError:
            value = None
        if isinstance(value, Mapping) and isinstance(value.get("choice"), str):
            text = str(value["choice"])
        if text in choices:
            return text
    normed = {c: _norm(c) for c in choices}
    for candidate in (text, text.splitlines()[0] if text else ""):
        target = _norm(candidate)
        exact = [c for c, v in normed.items() if v == target and v]
        if len(exact) == 1:
            return exact[0]
    haystack = f" {_norm(text)} "
    found = [c for c, v in normed.items() if v and f" {v} " in haystack]
    # Drop choices contained in a longer found choice ("left" inside "move left").
    found = [
        c for c in found if not any(o != c and f" {normed[c]} " in f" {normed[o]} " for o in found)
    ]
    return found[0] if len(found) == 1 else None


def parse_json_object(reply: str) -> dict[str, Any] | None:
    """The JSON object spanning the first ``{`` to the last ``}`` of ``reply``, or ``None``.

    Spanning braces tolerates the prose and code fences models put around JSON.
    """
    lo, hi = reply.find("{"), reply.rfind("}")
    if lo < 0 or hi <= lo:
        return None
    try:
        value = json.loads(reply[lo : hi + 1])
    except json.JSONDecodeError:
        return None
    return value if isinstance(value, dict) else None
