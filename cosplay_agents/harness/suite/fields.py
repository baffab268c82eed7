"""The value types of a suite's TOML, as pydantic types, and errors that name the key.

Suites are edited by hand, so every error starts with the key (``games.candy.episodes: must
be an integer from 1 to 100_000, got -3``) and says what is accepted; a ``KeyError`` from
deep in a run helps nobody. The structure (which keys a table takes, which are required, each
value's type and range) is declared once as pydantic types here and as models in
:mod:`~cosplay_agents.harness.suite.entries` and :mod:`~cosplay_agents.harness.suite.load`, in
strict mode (``episodes = 2.0``, ``"2"`` or ``true`` is not an integer; a TOML file never
needs a coercion). Pydantic's errors are then rewritten in the suite's words: each type
carries an :class:`Accepts` note of what it takes, found by walking the error's location
through the types. What pydantic cannot know (registered agent names, an agent's options,
game names, env keywords, secrets) is checked after it, by the entries' code, with the same
``key: message`` errors.
"""

from __future__ import annotations

import types
from collections.abc import Mapping
from functools import cache
from typing import Annotated, Any, Union, get_args, get_origin

from pydantic import AfterValidator, BaseModel, Field, Strict, Tag, TypeAdapter, ValidationError

from cosplay_agents.harness.games import game_spec

__all__ = [
    "MAX_CONCURRENCY",
    "MAX_EPISODES",
    "MAX_SEED",
    "MAX_STEPS",
    "Accepts",
    "Concurrency",
    "Episodes",
    "Label",
    "Seed",
    "Seeds",
    "Steps",
    "SuiteError",
    "Table",
    "bounded",
    "fail",
    "read_game",
    "read_int",
    "read_seed_range",
    "read_seeds",
    "read_str",
    "read_table",
    "validate",
    "validation_error",
]


class SuiteError(ValueError):
    """A suite file or override is invalid; the message starts with the offending key."""


def fail(key: str, message: str) -> SuiteError:
    """The error for ``key``: ``"key: message"``."""
    return SuiteError(f"{key}: {message}")


class Accepts:
    """What a type accepts, in words (``"an integer from 1 to 100_000"``): its errors say it."""

    __slots__ = ("text",)

    def __init__(self, text: str) -> None:
        self.text = text


#: Upper bounds of a suite's numbers. Far above any real protocol (the paper runs 16 episodes
#: per game), they turn a typo such as ``episodes = 100000000000`` into an error naming the key
#: instead of a ``MemoryError`` or a run that never ends.
MAX_EPISODES = 100_000
#: Seeds are 32-bit, the range every env's generator and the harness's derivation accept.
MAX_SEED = 2**32 - 1
#: The harness's hard ceiling on decisions per episode (``episode.MAX_DECISIONS``).
MAX_STEPS = 100_000
#: Episodes in flight.
MAX_CONCURRENCY = 4096


@cache  # one type per range, so its validator is built once
def bounded(minimum: int, maximum: int | None = None) -> Any:
    """The type of an integer in ``[minimum, maximum]`` (a bool is not an integer here)."""
    words = f"an integer >= {minimum}" if maximum is None else _range(minimum, maximum)
    return Annotated[int, Field(strict=True, ge=minimum, le=maximum), Accepts(words)]


def _range(minimum: int, maximum: int) -> str:
    return f"an integer from {minimum} to {maximum:_}"


def _distinct(seeds: list[int]) -> list[int]:
    seen: set[int] = set()
    for seed in seeds:
        if seed in seen:
            raise ValueError(f"seeds must be distinct; {seed} appears twice")
        seen.add(seed)
    return seeds


#: The integers of a suite, each with its range.
Episodes = bounded(1, MAX_EPISODES)
Seed = bounded(0, MAX_SEED)
Steps = bounded(1, MAX_STEPS)
Concurrency = bounded(1, MAX_CONCURRENCY)
NonEmpty = Annotated[str, Field(strict=True, min_length=1), Accepts("a non-empty string")]
#: A row label or agent name as written in a suite.
Label = NonEmpty
Table = Annotated[dict[str, Any], Strict(), Accepts("a table")]
Seeds = Annotated[
    list[Seed],  # type: ignore[valid-type]  (a type built at import)
    Strict(),
    Field(min_length=1, max_length=MAX_EPISODES),
    AfterValidator(_distinct),
    Accepts(f"a non-empty list of at most {MAX_EPISODES:_} distinct integers"),
]


def _show(value: Any) -> str:
    """``repr(value)``, shortened: a 5,000-digit number is not worth echoing in full."""
    text = repr(value) if not isinstance(value, int) or abs(value) < 10**30 else "a huge integer"
    return text if len(text) <= 80 else text[:77] + "..."


def _unwrap(tp: Any) -> tuple[Any, list[Any]]:
    """``tp`` without ``Annotated`` and ``| None``, and the metadata found on the way."""
    meta: list[Any] = []
    while True:
        if get_origin(tp) is Annotated:
            tp, *extra = get_args(tp)
            meta += extra
        elif get_origin(tp) in (Union, types.UnionType) and type(None) in get_args(tp):
            rest = [a for a in get_args(tp) if a is not type(None)]
            if len(rest) != 1:
                return tp, meta
            tp = rest[0]
        else:
            return tp, meta


def _is_model(tp: Any) -> bool:
    return isinstance(tp, type) and issubclass(tp, BaseModel)


def _tagged(tp: Any, tag: int | str) -> bool:
    return any(isinstance(m, Tag) and m.tag == tag for m in _unwrap(tp)[1])


def _walk(root: Any, loc: tuple[int | str, ...], prefix: str) -> tuple[str, Any, Any]:
    """The suite key of ``loc``, the type found there (or None), and the model holding it."""
    path, tp, owner = prefix, root, None
    for item in loc:
        tp, _ = _unwrap(tp)
        origin = get_origin(tp)
        if origin in (Union, types.UnionType):  # a tagged union: ``item`` is the tag
            tp = next((a for a in get_args(tp) if _tagged(a, item)), None)
            continue
        if isinstance(item, int):
            path += f"[{item}]"
            tp = get_args(tp)[0] if origin is list else None
            continue
        path = f"{path}.{item}" if path else str(item)
        if _is_model(tp):
            owner, field = tp, tp.model_fields.get(str(item))
            tp = None if field is None else field.annotation
            if field is not None and field.metadata:
                tp = Annotated[(tp, *field.metadata)]
        else:
            tp = get_args(tp)[1] if origin is dict else None
    return path, tp, owner


#: Errors whose input has the wrong kind of value: the message names its type, not its repr.
_KIND_ERRORS = {"dict_type", "list_type", "model_type", "model_attributes_type"}


def _message(error: Mapping[str, Any], root: Any, prefix: str) -> str:
    path, tp, owner = _walk(root, tuple(error["loc"]), prefix)
    kind = error["type"]
    if kind == "extra_forbidden" and owner is not None:
        return f"{path}: unknown key (accepted: {', '.join(sorted(owner.model_fields))})"
    if kind == "value_error":
        return f"{path}: {error['ctx']['error']}"
    bare, meta = _unwrap(tp)
    accepts = [m.text for m in meta if isinstance(m, Accepts)] or (["a table"] * _is_model(bare))
    if kind == "missing":
        return f"{path}: is required" + (f" ({accepts[-1]})" if accepts else "")
    if not accepts:  # no words of ours for it: pydantic's own message
        return f"{path}: {error['msg'][0].lower()}{error['msg'][1:]}"
    value = error["input"]
    got = type(value).__name__ if kind in _KIND_ERRORS else _show(value)
    return f"{path}: must be {accepts[-1]}, got {got}"


def validation_error(exc: ValidationError, root: Any, prefix: str = "") -> SuiteError:
    """``exc`` as one :class:`SuiteError`: every error, each ``key: message``, first first."""
    messages = [_message(e, root, prefix) for e in exc.errors(include_url=False)]
    return SuiteError("; ".join(dict.fromkeys(messages)))


@cache
def _adapter(tp: Any) -> TypeAdapter[Any]:
    return TypeAdapter(tp)


def validate(tp: Any, value: Any, key: str) -> Any:
    """``value`` validated as ``tp`` (a type or model of this module's kind) found at ``key``."""
    try:
        return _adapter(tp).validate_python(value)
    except ValidationError as exc:
        raise validation_error(exc, tp, key) from None


def read_int(value: Any, key: str, minimum: int = 0, maximum: int | None = None) -> int:
    """``value`` as an integer in ``[minimum, maximum]`` (a bool is not an integer here)."""
    return validate(bounded(minimum, maximum), value, key)


def read_str(value: Any, key: str) -> str:
    """``value`` as a non-empty string."""
    return validate(NonEmpty, value, key)


def read_table(value: Any, key: str) -> dict[str, Any]:
    """``value`` as a table (a copy)."""
    return dict(validate(Table, dict(value) if isinstance(value, Mapping) else value, key))


def read_game(raw: str, key: str) -> str:
    """The game-table key of the game ``raw`` names (any accepted name)."""
    try:
        return game_spec(raw).key
    except ValueError as exc:
        raise fail(key, str(exc)) from None


def read_seeds(values: Any, key: str) -> tuple[int, ...]:
    """A non-empty list of distinct seeds (each from 0 to :data:`MAX_SEED`), in order."""
    return tuple(validate(Seeds, list(values) if isinstance(values, tuple) else values, key))


def read_seed_range(
    start: Any, episodes: Any, start_key: str, episodes_key: str
) -> tuple[int, ...]:
    """``range(start, start + episodes)`` after checking both (each error names its key)."""
    n = read_int(episodes, episodes_key, 1, MAX_EPISODES)
    first = read_int(start, start_key, 0, MAX_SEED)
    if first + n - 1 > MAX_SEED:
        raise fail(start_key, f"the last seed ({first} + {n} - 1) must be <= {MAX_SEED}")
    return tuple(range(first, first + n))
