"""Validation of the skill bank's JSON document.

Decoding checks every field's presence and type before building anything, so a bad file
raises :class:`~cosplay_agents.skills.bank.BankFormatError` naming the field (``bank.skills[3]
.contract.add: expected a list of strings``) and never yields a half-loaded bank.
"""

from __future__ import annotations

from typing import Any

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


def _get(obj: Any, key: str, kind: type | tuple[type, ...], where: str) -> Any:
    if not isinstance(obj, dict):
        raise BankFormatError(f"{where}: expected an object, got {type(obj).__name__}")
    if key not in obj:
        raise BankFormatError(f"{where}.{key}: missing")
    value = obj[key]
    kinds = kind if isinstance(kind, tuple) else (kind,)
    bad_bool = isinstance(value, bool) and bool not in kinds
    if not isinstance(value, kinds) or bad_bool:
        names = "/".join(k.__name__ for k in kinds)
        raise BankFormatError(f"{where}.{key}: expected {names}, got {type(value).__name__}")
    return value


def _strs(obj: Any, key: str, where: str) -> tuple[str, ...]:
    items = _get(obj, key, list, where)
    if not all(isinstance(x, str) for x in items):
        raise BankFormatError(f"{where}.{key}: expected a list of strings")
    return tuple(items)


def _decode_instance(obj: Any, where: str) -> Instance:
    actions = _get(obj, "actions", dict, where)
    if not all(isinstance(k, str) and isinstance(v, int) for k, v in actions.items()):
        raise BankFormatError(f"{where}.actions: expected an object of integer counts")
    inst = Instance(
        episode_id=_get(obj, "episode_id", str, where),
        start=_get(obj, "start", int, where),
        end=_get(obj, "end", int, where),
        ret=float(_get(obj, "ret", (int, float), where)),
        add=_strs(obj, "add", where),
        delete=_strs(obj, "delete", where),
        pre=_strs(obj, "pre", where),
        actions=dict(actions),
        intention=_get(obj, "intention", str, where),
        update=_get(obj, "update", int, where),
    )
    if not 0 <= inst.start < inst.end:
        raise BankFormatError(f"{where}: need 0 <= start < end, got {inst.start}..{inst.end}")
    return inst


def _decode_skill(obj: Any, where: str) -> Skill:
    proto = _get(obj, "protocol", dict, where)
    pw = f"{where}.protocol"
    protocol = SkillProtocol(
        summary=_get(proto, "summary", str, pw),
        preconditions=_strs(proto, "preconditions", pw),
        plan=_strs(proto, "plan", pw),
        success_criteria=_strs(proto, "success_criteria", pw),
        abort_criteria=_strs(proto, "abort_criteria", pw),
        expected_duration=_get(proto, "expected_duration", int, pw),
        source=_get(proto, "source", str, pw),
    )
    con = _get(obj, "contract", dict, where)
    cw = f"{where}.contract"
    contract = EffectContract(
        add=_strs(con, "add", cw),
        delete=_strs(con, "delete", cw),
        support=_get(con, "support", int, cw),
        pass_rate=float(_get(con, "pass_rate", (int, float), cw)),
    )
    history = []
    for j, rec in enumerate(_get(obj, "history", list, where)):
        hw = f"{where}.history[{j}]"
        history.append(
            VersionRecord(
                version=_get(rec, "version", int, hw),
                update=_get(rec, "update", int, hw),
                reason=_get(rec, "reason", str, hw),
                add=_strs(rec, "add", hw),
                delete=_strs(rec, "delete", hw),
                summary=_get(rec, "summary", str, hw),
            )
        )
    status = _get(obj, "status", str, where)
    if status not in STATUSES:
        raise BankFormatError(f"{where}.status: {status!r} is not one of {STATUSES}")
    instances = [
        _decode_instance(x, f"{where}.instances[{j}]")
        for j, x in enumerate(_get(obj, "instances", list, where))
    ]
    return Skill(
        skill_id=_get(obj, "skill_id", str, where),
        name=_get(obj, "name", str, where),
        category=_get(obj, "category", str, where),
        version=_get(obj, "version", int, where),
        protocol=protocol,
        contract=contract,
        instances=instances,
        history=history,
        status=status,
        created=_get(obj, "created", int, where),
        last_used=_get(obj, "last_used", int, where),
        parent=_get(obj, "parent", str, where),
    )


def decode_bank_fields(data: Any) -> dict[str, Any]:
    """Validate a bank document; return the bank's fields, built (raises BankFormatError).

    ``SkillBank.from_dict`` builds the bank from them, so this module needs only the skill
    types, not the bank (which imports it).
    """
    if not isinstance(data, dict):
        raise BankFormatError(f"top level: expected an object, got {type(data).__name__}")
    version = _get(data, "schema_version", int, "bank")
    if version > SCHEMA_VERSION:
        raise BankFormatError(
            f"schema_version {version} is newer than this cosplay understands "
            f"({SCHEMA_VERSION}); upgrade cosplay to read it"
        )
    if version < 1:
        raise BankFormatError(f"bank.schema_version: {version} is not a valid version")
    skills: dict[str, Skill] = {}
    for j, obj in enumerate(_get(data, "skills", list, "bank")):
        skill = _decode_skill(obj, f"bank.skills[{j}]")
        if skill.skill_id in skills:
            raise BankFormatError(f"bank.skills[{j}].skill_id: duplicate id {skill.skill_id!r}")
        skills[skill.skill_id] = skill
    history = []
    for j, m in enumerate(_get(data, "history", list, "bank")):
        mw = f"bank.history[{j}]"
        history.append(
            Mutation(
                update=_get(m, "update", int, mw),
                op=_get(m, "op", str, mw),
                skills=_strs(m, "skills", mw),
                reason=_get(m, "reason", str, mw),
                evidence=dict(_get(m, "evidence", dict, mw)),
            )
        )
    growth = []
    for j, g in enumerate(_get(data, "growth", list, "bank")):
        gw = f"bank.growth[{j}]"
        fields = ("update", "discovered", "active", "merged", "split", "retired")
        growth.append(GrowthPoint(*(_get(g, k, int, gw) for k in fields)))
    buffer = [
        _decode_instance(x, f"bank.buffer[{j}]")
        for j, x in enumerate(_get(data, "buffer", list, "bank"))
    ]
    return {
        "game": _get(data, "game", str, "bank"),
        "skills": skills,
        "history": history,
        "growth": growth,
        "updates": _get(data, "updates", int, "bank"),
        "next_id": _get(data, "next_id", int, "bank"),
        "buffer": buffer,
    }
