"""A ``Text`` space that ``AsyncVectorEnv``'s shared memory carries correctly.

Why this exists: Gymnasium's ``AsyncVectorEnv`` (1.x, shared memory on by default) calls
``read_from_shared_memory`` *once*, in its constructor, and hands back that object after every
``reset``/``step``. For ``Box`` the object is a numpy view of the buffer, so it tracks what the
workers write. For ``Text`` it is a tuple of strings decoded right then from the still-zeroed
buffer: code 0 is ``charset[0]`` (``"0"`` for ``string.printable``), so every later
observation reads as ``max_length`` zeros (``'000...'``, 16,384 characters for our envs) no
matter what the workers wrote. ``shared_memory=False`` avoids it, but it is the default that
users hit.

:class:`PromptText` is a ``spaces.Text`` (``isinstance`` checks, sampling, flattening and
``check_env`` are unchanged) with its own shared-memory functions, registered through the
``singledispatch`` hooks Gymnasium provides for custom spaces:

- the buffer holds the ASCII bytes of each env's text, NUL-padded (no charset character is NUL),
  which is 4x smaller than Gymnasium's int32 codes and is written with one slice copy;
- reading returns :class:`SharedTexts`, a live read-only sequence that decodes the buffer
  when indexed, so the object read once keeps telling the truth. ``deepcopy`` (what
  ``AsyncVectorEnv(copy=True)``, the default, applies) gives a plain ``tuple`` of ``str``,
  exactly what ``SyncVectorEnv`` returns.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Iterator, Sequence
from typing import Any, overload

import numpy as np
from gymnasium import spaces
from gymnasium.vector.utils.shared_memory import (
    create_shared_memory,
    read_from_shared_memory,
    write_to_shared_memory,
)

__all__ = ["PromptText", "SharedTexts"]


class PromptText(spaces.Text):
    """``spaces.Text`` over an ASCII charset, with correct async-vector shared memory.

    The charset must be ASCII without NUL: the shared buffer stores one byte per character
    and NUL marks the end of a text.
    """

    def __init__(self, max_length: int, *, min_length: int = 0, charset: str) -> None:
        """Build the space; refuses a charset the byte buffer could not hold."""
        if not charset.isascii() or "\0" in charset:
            raise ValueError("PromptText needs an ASCII charset without NUL")
        super().__init__(max_length=max_length, min_length=min_length, charset=charset)


class SharedTexts(Sequence[str]):
    """The batch of texts in a shared buffer, decoded each time it is read.

    Read-only and live, like the numpy views Gymnasium returns for ``Box`` parts;
    ``copy.deepcopy`` (and :meth:`__deepcopy__`) freezes it into a ``tuple`` of ``str``.
    """

    def __init__(self, buffer: Any, n: int, max_length: int) -> None:
        """Wrap ``buffer`` (a ``multiprocessing`` byte array of ``n * max_length`` bytes)."""
        self._rows = np.frombuffer(buffer.get_obj(), dtype=np.uint8).reshape(n, max_length)

    def __len__(self) -> int:
        """The number of envs."""
        return self._rows.shape[0]

    @overload
    def __getitem__(self, index: int) -> str: ...
    @overload
    def __getitem__(self, index: slice) -> tuple[str, ...]: ...
    def __getitem__(self, index: int | slice) -> str | tuple[str, ...]:
        """Env ``index``'s text, decoded now (a tuple of texts for a slice)."""
        if isinstance(index, slice):
            return tuple(self[i] for i in range(len(self))[index])
        return self._rows[index].tobytes().split(b"\0", 1)[0].decode("ascii")

    def __iter__(self) -> Iterator[str]:
        """The texts in env order."""
        return (self[i] for i in range(len(self)))

    def __eq__(self, other: object) -> bool:
        """Equal to any sequence holding the same texts (a tuple from ``SyncVectorEnv``)."""
        if isinstance(other, Sequence) and not isinstance(other, str):
            return tuple(self) == tuple(other)
        return NotImplemented

    __hash__ = None  # type: ignore[assignment]  # live contents: not hashable

    def __deepcopy__(self, memo: dict[int, Any]) -> tuple[str, ...]:
        """A frozen ``tuple`` of the texts now: what ``copy=True`` vector envs return."""
        return tuple(self)

    def __repr__(self) -> str:
        """The texts now, shown as a tuple."""
        return f"SharedTexts({tuple(self)!r})"


@create_shared_memory.register(PromptText)
def _create(space: PromptText, n: int = 1, ctx: Any = mp) -> Any:
    """One byte per character for each of the ``n`` envs."""
    return ctx.Array("B", n * space.max_length)


@read_from_shared_memory.register(PromptText)
def _read(space: PromptText, shared_memory: Any, n: int = 1) -> SharedTexts:
    """A live view (not a one-off decode: ``AsyncVectorEnv`` reads only once)."""
    return SharedTexts(shared_memory, n, space.max_length)


@write_to_shared_memory.register(PromptText)
def _write(space: PromptText, index: int, value: str, shared_memory: Any) -> None:
    """Store env ``index``'s text as NUL-padded ASCII; a text outside the space is an error."""
    data = value.encode("ascii")  # a non-ASCII text is outside the space: fail loudly here
    size = space.max_length
    if len(data) > size:
        raise ValueError(f"text of {len(data)} characters exceeds the space's max_length {size}")
    row = np.frombuffer(shared_memory.get_obj(), dtype=np.uint8)[index * size : (index + 1) * size]
    row[: len(data)] = np.frombuffer(data, dtype=np.uint8)
    row[len(data) :] = 0
