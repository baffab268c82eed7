"""Validation of the skill bank's JSON document, as pydantic models of its layout.

The models below mirror the file (``schema_version``, ``skills`` with their protocol,
contract, instances and history, the bank's mutation log, growth and buffer) in strict mode:
an integer field takes an integer and not ``true`` or ``"3"``, a number field takes an
integer or a float, a string list takes only strings. Keys the layout does not know are
ignored, as before. A bad file raises :class:`~cosplay_agents.skills.bank.BankFormatError`
naming the field and what it needed (``bank.skills[3].contract.add: expected a list of
strings (item [0] is int)``), built from pydantic's first error, and never yields a
half-loaded bank. What pydantic cannot say from one field stays here in code: a
``schema_version`` newer than this cosplay reads (checked first, since a newer layout may not
match these models at all) and two skills with one id.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, ValidationError, model_validator

from cosplay_agents.skills.skill import (
    SCHEMA_VERSION,
    STATUSES,
    BankFormatError,
    EffectContract,
    GrowthPoint,
    Instance,
    Mutation,
    Skill,
    SkillProtocol,
    VersionRecord,
)

__all__ = ["decode_bank_fields"]


class _Layout(BaseModel):
    """Strict types, unknown keys ignored (a field a later layout adds is not an error)."""

    model_config = ConfigDict(strict=True, extra="ignore", frozen=True)


class _Version(_Layout):
    schema_version: int


class _Instance(_Layout):
    episode_id: str
    start: int
    end: int
    ret: float
    add: list[str]
    delete: list[str]
    pre: list[str]
    actions: dict[str, int]
    intention: str
    update: int

    @model_validator(mode="after")
    def _ordered(self) -> _Instance:
        if not 0 <= self.start < self.end:
            raise ValueError(f"need 0 <= start < end, got {self.start}..{self.end}")
        return self

    def build(self) -> Instance:
        return Instance(
            episode_id=self.episode_id,
            start=self.start,
            end=self.end,
            ret=self.ret,
            add=tuple(self.add),
            delete=tuple(self.delete),
            pre=tuple(self.pre),
            actions=dict(self.actions),
            intention=self.intention,
            update=self.update,
        )


class _Protocol(_Layout):
    summary: str
    preconditions: list[str]
    plan: list[str]
    success_criteria: list[str]
    abort_criteria: list[str]
    expected_duration: int
    source: str


class _Contract(_Layout):
    add: list[str]
    delete: list[str]
    support: int
    pass_rate: float


class _VersionRecord(_Layout):
    version: int
    update: int
    reason: str
    add: list[str]
    delete: list[str]
    summary: str


class _Skill(_Layout):
    skill_id: str
    name: str
    category: str
    version: int
    protocol: _Protocol
    contract: _Contract
    instances: list[_Instance]
    history: list[_VersionRecord]
    status: Literal[STATUSES]  # type: ignore[valid-type]  (the tuple's values)
    created: int
    last_used: int
    parent: str

    def build(self) -> Skill:
        p, c = self.protocol, self.contract
        return Skill(
            skill_id=self.skill_id,
            name=self.name,
            category=self.category,
            version=self.version,
            protocol=SkillProtocol(
                summary=p.summary,
                preconditions=tuple(p.preconditions),
                plan=tuple(p.plan),
                success_criteria=tuple(p.success_criteria),
                abort_criteria=tuple(p.abort_criteria),
                expected_duration=p.expected_duration,
                source=p.source,
            ),
            contract=EffectContract(tuple(c.add), tuple(c.delete), c.support, c.pass_rate),
            instances=[i.build() for i in self.instances],
            history=[
                VersionRecord(
                    h.version, h.update, h.reason, tuple(h.add), tuple(h.delete), h.summary
                )
                for h in self.history
            ],
            status=self.status,
            created=self.created,
            last_used=self.last_used,
            parent=self.parent,
        )


class _Mutation(_Layout):
    update: int
    op: str
    skills: list[str]
    reason: str
    evidence: dict[str, Any]


class _Growth(_Layout):
    update: int
    discovered: int
    active: int
    merged: int
    split: int
    retired: int


class _Bank(_Layout):
    schema_version: int
    game: str
    skills: list[_Skill]
    history: list[_Mutation]
    growth: list[_Growth]
    updates: int
    next_id: int
    buffer: list[_Instance]


#: What each pydantic error type means in this file's words ("expected int, got str").
_EXPECTED = {
    "int_type": "int",
    "float_type": "int/float",
    "string_type": "str",
    "list_type": "list",
    "dict_type": "dict",
    "model_type": "an object",
    "model_attributes_type": "an object",
}


def _path(loc: tuple[int | str, ...]) -> str:
    """``("skills", 3, "contract", "add")`` -> ``bank.skills[3].contract.add``."""
    if not loc:
        return "top level"
    text = "bank"
    for part in loc:
        text += f"[{part}]" if isinstance(part, int) else f".{part}"
    return text


def _message(error: Any) -> str:
    """One pydantic error as ``path: what was expected, got what``."""
    loc, kind, got = tuple(error["loc"]), error["type"], type(error["input"]).__name__
    if kind == "missing":
        return f"{_path(loc)}: missing"
    if len(loc) >= 2 and loc[-2] == "actions" and kind in ("int_type", "string_type"):
        return f"{_path(loc[:-1])}: expected an object of integer counts"
    if kind == "string_type" and loc and isinstance(loc[-1], int):
        return f"{_path(loc[:-1])}: expected a list of strings (item [{loc[-1]}] is {got})"
    if kind == "literal_error":
        return f"{_path(loc)}: {error['input']!r} is not one of {STATUSES}"
    if kind == "value_error":
        return f"{_path(loc)}: {error['ctx']['error']}"
    if kind in _EXPECTED:
        return f"{_path(loc)}: expected {_EXPECTED[kind]}, got {got}"
    return f"{_path(loc)}: {error['msg']}"  # a check not listed above: pydantic's own words


def _validate(model: type[_Layout], data: Any) -> Any:
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        errors = exc.errors(include_url=False)
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        raise BankFormatError(_message(errors[0]) + more) from None


def decode_bank_fields(data: Any) -> dict[str, Any]:
    """Validate a bank document; return the bank's fields, built (raises BankFormatError).

    ``SkillBank.from_dict`` builds the bank from them, so this module needs only the skill
    types, not the bank (which imports it).
    """
    version = _validate(_Version, data).schema_version
    if version > SCHEMA_VERSION:
        raise BankFormatError(
            f"schema_version {version} is newer than this cosplay understands "
            f"({SCHEMA_VERSION}); upgrade cosplay to read it"
        )
    if version < 1:
        raise BankFormatError(f"bank.schema_version: {version} is not a valid version")
    bank = _validate(_Bank, data)
    skills: dict[str, Skill] = {}
    for j, doc in enumerate(bank.skills):
        if doc.skill_id in skills:
            raise BankFormatError(f"bank.skills[{j}].skill_id: duplicate id {doc.skill_id!r}")
        skills[doc.skill_id] = doc.build()
    return {
        "game": bank.game,
        "skills": skills,
        "history": [
            Mutation(m.update, m.op, tuple(m.skills), m.reason, dict(m.evidence))
            for m in bank.history
        ],
        "growth": [
            GrowthPoint(g.update, g.discovered, g.active, g.merged, g.split, g.retired)
            for g in bank.growth
        ],
        "updates": bank.updates,
        "next_id": bank.next_id,
        "buffer": [i.build() for i in bank.buffer],
    }
