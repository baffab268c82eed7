"""The layout of a suite's TOML document as pydantic models: keys, types and bounds.

:class:`SuiteFile` is the document; :class:`AgentTable`, :class:`OpponentTable` and
:class:`GameTable` its tables; :data:`AgentItem` / :data:`OpponentItem` the values that are an
agent name or a table (a union told apart by the value's type, so an error speaks of the one
form the user wrote). Every table takes only its own keys, in strict mode (``episodes = 2.0``,
``"2"`` or ``true`` is not an integer: a TOML file never needs a coercion), with the value
types and error wording of :mod:`~cosplay_agents.harness.suite.fields`. A document that breaks
the layout fails here, every violation named by its key, before
:mod:`~cosplay_agents.harness.suite.entries` makes the checks a schema cannot (registered agent
names, options, game names, env keywords, secrets).
"""

from __future__ import annotations

from typing import Annotated, Any, Union

from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag

from cosplay_agents.harness.suite.fields import (
    Accepts,
    Concurrency,
    Episodes,
    Label,
    Seed,
    Seeds,
    Steps,
    Table,
)

__all__ = [
    "AGENT_KEYS",
    "GAME_KEYS",
    "OPPONENT_KEYS",
    "AgentItem",
    "AgentTable",
    "GameTable",
    "OpponentItem",
    "OpponentTable",
    "SuiteFile",
    "SuiteName",
]


class _Table(BaseModel):
    """A suite table: only its own keys, strict types (TOML never needs a coercion)."""

    model_config = ConfigDict(strict=True, extra="forbid", frozen=True)


class AgentTable(_Table):
    """An ``[[agents]]`` table: the agent, its row label, its budget and its options."""

    name: Label
    label: Label | None = None
    episodes: Episodes | None = None
    max_steps: Steps | None = None
    options: Table = Field(default_factory=dict)
    games: Annotated[list[Label], Accepts("a list of game keys")] | None = None


class OpponentTable(_Table):
    """An ``opponents`` table: an agent entry's identity keys, no budget."""

    name: Label
    label: Label | None = None
    options: Table = Field(default_factory=dict)


def _name_or_table(value: Any) -> str | None:
    return "name" if isinstance(value, str) else "table" if isinstance(value, dict) else None


AgentItem = Annotated[
    Union[Annotated[Label, Tag("name")], Annotated[AgentTable, Tag("table")]],  # noqa: UP007
    Discriminator(_name_or_table),
    Accepts("an agent name or an [[agents]] table"),
]
OpponentItem = Annotated[
    Union[Annotated[Label, Tag("name")], Annotated[OpponentTable, Tag("table")]],  # noqa: UP007
    Discriminator(_name_or_table),
    Accepts("an agent name or an opponents table (name, label, options)"),
]


SeatList = Annotated[list[Label], Field(min_length=1), Accepts("a non-empty list of seats")]


class GameTable(_Table):
    """A ``[games.KEY]`` table: the seeds, the step cap, and a multi-player game's seating."""

    episodes: Episodes | None = None
    seeds: Seeds | None = None
    seed_start: Seed | None = None
    max_steps: Steps | None = None
    opponents: OpponentItem | None = None
    seats: SeatList | None = None
    env_kwargs: Table = Field(default_factory=dict)


AGENT_KEYS = set(AgentTable.model_fields)
OPPONENT_KEYS = set(OpponentTable.model_fields)
GAME_KEYS = set(GameTable.model_fields)


#: A suite name: part of every episode id and file name, so only the characters ids keep.
SuiteName = Annotated[
    str,
    Field(strict=True, pattern=r"^[A-Za-z0-9._-]+$"),
    Accepts("a name matching [A-Za-z0-9._-]+"),
]


class SuiteFile(_Table):
    """A suite's TOML document (see :mod:`~cosplay_agents.harness.suite.load`, docs/harness.md)."""

    name: SuiteName | None = None  # default: the file's stem
    description: Annotated[str, Accepts("a string")] = ""
    agents: Annotated[
        list[AgentItem],
        Field(min_length=1),
        Accepts("a non-empty list of agent names or tables"),
    ]
    concurrency: Concurrency = 8
    trajectories: Annotated[bool, Accepts("true or false")] = True
    opponents: OpponentItem | None = None
    games: Annotated[
        dict[str, GameTable],
        Field(min_length=1),
        Accepts("a table of at least one game table, e.g. [games.tetris]"),
    ]
