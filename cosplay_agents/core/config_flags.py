"""Command-line flags derived from a documented config: each setting is stated once.

A config dataclass (or a function's keyword parameters) already says everything a flag needs:
its name (``group_size`` -> ``--group-size``), its type (the annotation), its default and its
meaning (the field's entry in the class docstring's ``Attributes:`` section, or the function's
``Args:``). :class:`Flags` reads them there, so a command's parser cannot drift from the config
it fills, and a new field is a new flag with no second edit. Turning the parsed namespace back
into keyword arguments is the same object's :meth:`Flags.values`.

Supported annotations: ``str``, ``int``, ``float``, ``Path``, ``bool`` (``--name`` when the
default is False, ``--no-name`` when it is True), ``X | None`` of those (default None), and
``tuple[X, ...]`` (zero or more values). Anything else (a nested config, a dict, a union of
several types) needs a ``parsers`` entry or an ``exclude``; it is refused rather than guessed.
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import re
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["Flags", "documented"]

#: Annotations a flag reads directly with ``type=``.
_SCALARS: tuple[type, ...] = (str, int, float, Path)
#: A Google-style section header (``Attributes:``, ``Raises:``...).
_SECTION = re.compile(r"^(\s*)([A-Z][A-Za-z ]*):\s*$")
#: A parameter's entry in that section: ``name: text`` or ``name (type): text``.
_ENTRY = re.compile(r"^(\w+)(?:\s*\([^)]*\))?:\s*(.*)$")


def documented(source: Callable[..., Any]) -> dict[str, str]:
    """Each parameter's entry in ``source``'s docstring, as one line of plain text.

    A class is read from its ``Attributes:`` section, a function from its ``Args:``. Entries
    run over several indented lines. The text ends up in ``--help``, so reST markup goes:
    double backquotes are dropped and a role shows its target (``:class:`~a.b.C``` as ``C``).
    """
    section = "Attributes" if inspect.isclass(source) else "Args"
    lines = (inspect.getdoc(source) or "").splitlines()
    entries: dict[str, list[str]] = {}
    inside, entry_indent, name = False, None, ""
    for line in lines:
        header = _SECTION.match(line)
        if header:
            inside, entry_indent, name = header.group(2) == section, None, ""
            continue
        if not inside or not line.strip():
            continue
        indent = len(line) - len(line.lstrip())
        if entry_indent is None:
            entry_indent = indent
        if indent == entry_indent and (entry := _ENTRY.match(line.strip())):
            name = entry.group(1)
            entries[name] = [entry.group(2)]
        elif indent > entry_indent and name:
            entries[name].append(line.strip())
        else:  # text back at the section's own level: the section has ended
            inside = False
    return {key: _plain(" ".join(words)) for key, words in entries.items()}


def _plain(text: str) -> str:
    """The markup as a terminal should show it: a role gives its target (the last part after ~)."""
    text = re.sub(r":\w+:`(~?)([^`]*)`", lambda m: m[2].rsplit(".", 1)[-1] if m[1] else m[2], text)
    return text.replace("``", "")


@dataclass(frozen=True)
class _Parameter:
    """One parameter of the source: what its flag is built from."""

    name: str
    annotation: Any
    default: Any
    required: bool
    help: str = ""


@dataclass(frozen=True)
class Flags:
    """The flags of one config, and the way back from parsed arguments to its keywords.

    Attributes:
        source: a dataclass (its init fields) or a function (its parameters).
        prefix: put before each name, in the flag and in the namespace (``"lora_"``:
            ``LoraSettings.r`` is ``--lora-r``, read back as ``r``).
        only: the parameters that get flags (default: all of them, less ``exclude``).
        exclude: parameters with no flag (the command builds them another way).
        unset: parameters whose flag defaults to None, meaning "not given", mapped to the
            text that says what happens then (the help shows it as the default).
        parsers: parameters read by a function of one string instead of their annotation
            (raise ``argparse.ArgumentTypeError`` or ``ValueError`` for a bad value).
    """

    source: Callable[..., Any]
    prefix: str = ""
    only: tuple[str, ...] | None = None
    exclude: tuple[str, ...] = ()
    unset: Mapping[str, str] = field(default_factory=dict)
    parsers: Mapping[str, Callable[[str], Any]] = field(default_factory=dict)

    def _chosen(self) -> list[_Parameter]:
        """The chosen parameters in declaration order, each with its type, default and help.

        Raises:
            ValueError: a name in ``only``, ``exclude``, ``unset`` or ``parsers`` that the
                source does not have, or a chosen parameter that its docstring leaves out.
        """
        params = _parameters(self.source)
        named = {*(self.only or ()), *self.exclude, *self.unset, *self.parsers}
        if unknown := sorted(named - {p.name for p in params}):
            raise ValueError(f"{self.source.__qualname__} has no parameter(s) {unknown}")
        docs = documented(self.source)
        out = []
        for p in params:
            if p.name in self.exclude or (self.only is not None and p.name not in self.only):
                continue
            if p.name not in docs:
                raise ValueError(f"{self.source.__qualname__}.{p.name} is not documented")
            if p.name in self.unset:
                p = dataclasses.replace(p, default=None, required=False)
            out.append(dataclasses.replace(p, help=docs[p.name]))
        return out

    def add_to(self, parser: argparse.ArgumentParser) -> None:
        """Add one flag per chosen parameter to ``parser``.

        Raises:
            TypeError: a chosen parameter whose annotation has no flag form and no parser.
        """
        for p in self._chosen():
            dest = self.prefix + p.name
            flag = "--" + dest.replace("_", "-")
            shown = self.unset.get(p.name, p.default)
            if _bare(p.annotation) is bool and p.name not in self.parsers:
                off = p.default is True
                parser.add_argument(
                    f"--no-{flag[2:]}" if off else flag,
                    dest=dest,
                    action="store_false" if off else "store_true",
                    help=_help(p.help, None),
                )
                continue
            kind = self._kind(p)
            parser.add_argument(
                flag,
                dest=dest,
                required=p.required,
                default=None if p.required else p.default,
                help=_help(p.help, shown, always=p.name in self.unset),
                **kind,
            )

    def values(self, args: argparse.Namespace) -> dict[str, Any]:
        """The chosen parameters' values in ``args``, by parameter name (tuples as tuples)."""
        out = {}
        for p in self._chosen():
            value = getattr(args, self.prefix + p.name)
            if isinstance(value, list) and typing.get_origin(_bare(p.annotation)) is tuple:
                value = tuple(value)
            out[p.name] = value
        return out

    def _kind(self, p: _Parameter) -> dict[str, Any]:
        """The ``add_argument`` keywords that read ``p``'s type: ``type``, ``nargs``."""
        if p.name in self.parsers:
            return {"type": _named(self.parsers[p.name], p.name)}
        bare = _bare(p.annotation)
        if bare in _SCALARS:
            return {"type": bare}
        args = typing.get_args(bare)
        if typing.get_origin(bare) is tuple and len(args) == 2 and args[1] is Ellipsis:
            if args[0] in _SCALARS:
                return {"type": args[0], "nargs": "*"}
        raise TypeError(
            f"{self.source.__qualname__}.{p.name}: no flag reads {p.annotation!r}; give it a "
            "parser or exclude it"
        )


def _parameters(source: Callable[..., Any]) -> list[_Parameter]:
    """Each parameter a caller of ``source`` may set, with its annotation and default."""
    hints = typing.get_type_hints(source)
    out = []
    if dataclasses.is_dataclass(source):
        for f in dataclasses.fields(source):
            if not f.init:
                continue
            if f.default is not dataclasses.MISSING:
                out.append(_Parameter(f.name, hints[f.name], f.default, required=False))
            elif f.default_factory is not dataclasses.MISSING:
                out.append(_Parameter(f.name, hints[f.name], f.default_factory(), required=False))
            else:
                out.append(_Parameter(f.name, hints[f.name], None, required=True))
        return out
    for param in inspect.signature(source).parameters.values():
        if param.kind in (param.VAR_POSITIONAL, param.VAR_KEYWORD):
            continue
        required = param.default is inspect.Parameter.empty
        default = None if required else param.default
        out.append(_Parameter(param.name, hints.get(param.name, str), default, required))
    return out


def _bare(annotation: Any) -> Any:
    """``X`` for ``X | None``; any other annotation as it is."""
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        rest = [a for a in typing.get_args(annotation) if a is not type(None)]
        if len(rest) == 1:
            return rest[0]
    return annotation


def _named(parse: Callable[[str], Any], name: str) -> Callable[[str], Any]:
    """``parse`` under the parameter's name, which argparse shows for a bad value.

    ``argument --limit: invalid limit value: 'x'`` rather than ``invalid _limit value`` or
    ``invalid <lambda> value``; an ``ArgumentTypeError``'s own message is shown as it is.
    """

    def reader(text: str) -> Any:
        return parse(text)

    reader.__name__ = name
    return reader


def _help(text: str, default: Any, *, always: bool = False) -> str:
    """The flag's help: its documentation, then its default where that does not say it.

    A default of None, False or empty means "not given" and is left out; ``always`` shows it
    even where the text mentions a default (that text is about the config, not the flag).
    """
    text = text.rstrip(".")  # argparse's own help lines end without one
    quiet = default is None or default is False or default == () or default == ""
    if not quiet and (always or "default" not in text.lower()):
        shown = ",".join(map(str, default)) if isinstance(default, tuple) else default
        text = f"{text} (default: {shown})"
    return text.replace("%", "%%")  # argparse formats help with %
