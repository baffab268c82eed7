"""Symbolic conditions over predicates: the small language skill protocols and contracts use.

Skill preconditions, success and abort criteria are strings. The bank's template protocols
(and the reference code's) write them as predicate literals, so they can be *checked* rather
than merely shown to the model:

* ``key`` (a boolean predicate is true), ``not key`` / ``!key`` (it is false);
* ``key=value`` / ``key!=value`` (string or integer predicate);
* ``key<N``, ``key<=N``, ``key>N``, ``key>=N`` (integer predicate);
* ``key rises`` / ``key falls`` and the contract trends ``key:up`` / ``key:down`` (compared with
  the state the skill started in);
* the template's ``precondition lost: <cond>`` (holds when ``<cond>`` no longer holds) and
  ``no contract effect after N steps``.

Anything else (free prose an LLM wrote) is *unknown*: :func:`evaluate` returns ``None`` and the
caller neither rewards nor punishes the skill for it, so prose criteria never fire by accident.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

__all__ = [
    "Predicates",
    "SkillContext",
    "contract_progress",
    "evaluate",
    "literal_status",
    "signed_holds",
]

Predicates = Mapping[str, bool | int | str]

_KEY = r"[A-Za-z_][\w.]*"
_COMPARE = re.compile(rf"^({_KEY})\s*(<=|>=|!=|==|=|<|>)\s*(\S+)$")
_TREND = re.compile(rf"^({_KEY})(?::|\s+)(up|down|rises|falls)$")
_LOST = re.compile(r"^precondition lost:\s*(.+)$", re.IGNORECASE)
_NO_EFFECT = re.compile(r"^no contract effect after\s+(\d+)\s+steps?$", re.IGNORECASE)
_NEGATION = re.compile(rf"^(?:not\s+|!)({_KEY})$", re.IGNORECASE)
_BARE = re.compile(rf"^{_KEY}$")


@dataclass(frozen=True)
class SkillContext:
    """What a condition about a running skill can refer to.

    Attributes:
        start: predicates when the skill started (trends compare against them).
        steps: steps the skill has run.
        contract: the skill's signed contract literals (for ``no contract effect``).
    """

    start: Predicates
    steps: int = 0
    contract: tuple[str, ...] = ()


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _as_int(text: str) -> int | None:
    try:
        return int(text)
    except ValueError:
        return None


def literal_status(literal: str, state: Predicates) -> bool | None:
    """Truth of one unsigned state literal in ``state``; ``None`` if it cannot be judged.

    A key that is absent from ``state`` gives ``None`` (missing, not false), because games
    only report predicates that apply to the current phase.
    """
    text = literal.strip()
    negated = _NEGATION.match(text)
    if negated:
        value = state.get(negated.group(1))
        return None if not isinstance(value, bool) else not value
    if _BARE.match(text):
        value = state.get(text)
        return value if isinstance(value, bool) else None
    compare = _COMPARE.match(text)
    if not compare:
        return None
    key, op, raw = compare.groups()
    if key not in state:
        return None
    value = state[key]
    if op in ("=", "==", "!="):
        if isinstance(value, bool):
            equal = raw.lower() == str(value).lower()
        else:
            equal = str(value) == raw
        return equal if op != "!=" else not equal
    number = _as_int(raw)
    if number is None or not _is_int(value):
        return None
    return {"<": value < number, "<=": value <= number, ">": value > number, ">=": value >= number}[
        op
    ]


def _trend(key: str, direction: str, start: Predicates, now: Predicates) -> bool | None:
    a, b = start.get(key), now.get(key)
    if not (_is_int(a) and _is_int(b)):
        return None
    return b > a if direction in ("up", "rises") else b < a  # type: ignore[operator]


def signed_holds(signed: str, start: Predicates, now: Predicates) -> bool:
    """Whether a signed contract literal (``+lit`` / ``-lit``) is satisfied from start to now.

    ``+key:up`` holds when the integer rose; ``+lit`` when ``lit`` holds now but did not at the
    start; ``-lit`` when it held at the start and no longer does. An unsigned literal is read
    as ``+lit``.
    """
    sign, lit = (signed[0], signed[1:]) if signed[:1] in ("+", "-") else ("+", signed)
    trend = _TREND.match(lit)
    if trend and sign == "+":
        return bool(_trend(trend.group(1), trend.group(2), start, now))
    was, is_now = literal_status(lit, start), literal_status(lit, now)
    if sign == "+":
        return is_now is True and was is not True
    return was is True and is_now is not True


def contract_progress(
    contract: Iterable[str], start: Predicates, now: Predicates
) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Split contract literals into (satisfied, pending) since the skill started, in order."""
    done, pending = [], []
    for lit in contract:
        (done if signed_holds(lit, start, now) else pending).append(lit)
    return tuple(done), tuple(pending)


def evaluate(condition: str, now: Predicates, context: SkillContext | None = None) -> bool | None:
    """Truth of one protocol condition now, or ``None`` when it is prose or cannot be judged."""
    text = condition.strip()
    lost = _LOST.match(text)
    if lost:
        inner = evaluate(lost.group(1), now, context)
        return None if inner is None else not inner
    no_effect = _NO_EFFECT.match(text)
    if no_effect:
        if context is None or not context.contract:
            return None
        done, _ = contract_progress(context.contract, context.start, now)
        return context.steps >= int(no_effect.group(1)) and not done
    trend = _TREND.match(text)
    if trend:
        if context is None:
            return None
        return _trend(trend.group(1), trend.group(2), context.start, now)
    if text.lower().startswith("not ") and not _NEGATION.match(text):
        inner = evaluate(text[4:], now, context)
        return None if inner is None else not inner
    return literal_status(text, now)
