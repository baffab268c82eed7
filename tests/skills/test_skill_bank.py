"""Bank storage, validation, maintenance operations and the LLM plug-in points."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import pytest

from cosplay_agents.core.adapters import DEFAULT_ADAPTERS
from cosplay_agents.core.chat import ChatBackend, ChatResult, Usage, UsageMeter
from cosplay_agents.skills import BankFormatError, EffectContract, Instance, Skill, SkillBank
from cosplay_agents.skills.contracts import ContractConfig, consensus, learn_contracts, pass_rate
from cosplay_agents.skills.llm_hooks import (
    LLM_STAGES,
    LLMCounts,
    StageCounts,
    ask_json,
    choose,
    stage_model,
)
from cosplay_agents.skills.maintenance import MaintenanceConfig, cluster, maintain
from cosplay_agents.skills.pipeline import UpdateReport
from cosplay_agents.skills.protocol_text import write_protocol
from cosplay_agents.skills.stats import gini, reusability


class ScriptedBackend:
    """Replies from a fixed script, recording every request (an in-process ChatBackend).

    The parsing rules are tested here without a server; ``test_stage_backends.py`` drives
    the same stages through the fake OpenAI-compatible server and the local model.
    """

    name = "scripted"

    def __init__(self, replies: Sequence[str]) -> None:
        self.replies = list(replies)
        self.requests: list[dict] = []
        self.meter = UsageMeter()

    def chat(self, messages: Sequence[Mapping[str, str]], *, adapter=None, choices=None):
        self.requests.append({"messages": list(messages), "adapter": adapter, "choices": choices})
        self.meter.record(Usage(), adapter)
        return ChatResult([self.replies.pop(0) if self.replies else ""], Usage(), self.name)

    async def achat(self, messages, **options):
        return self.chat(messages, **options)

    def close(self) -> None:
        pass


def inst(ep: str, start: int, add=(), delete=(), length: int = 5, update: int = 1) -> Instance:
    return Instance(
        ep,
        start,
        start + length,
        1.0,
        tuple(add),
        tuple(delete),
        pre=("ready",),
        actions={"up": length},
        intention="BUILD",
        update=update,
    )


def skill_with(bank: SkillBank, instances: list[Instance], add=(), delete=()) -> Skill:
    sid = bank.new_skill_id()
    skill = Skill(
        sid,
        sid,
        "BUILD",
        contract=EffectContract(tuple(add), tuple(delete), len(instances), 1.0),
        instances=list(instances),
        last_used=bank.updates,
    )
    bank.skills[sid] = skill
    return skill


def test_scripted_backend_is_a_chat_backend():
    assert isinstance(ScriptedBackend([]), ChatBackend)


def test_choose_and_ask_json_are_defensive():
    b = ScriptedBackend(['"approve".', "maybe", 'Sure: ```{"add": ["x"]}```', "no json"])
    assert choose(b, [], ["approve", "veto"], function="curator") == "approve"
    assert choose(b, [], ["approve", "veto"], function="curator") is None
    assert ask_json(b, [], function="contract") == {"add": ["x"]}
    assert ask_json(b, [], function="contract") is None
    assert b.requests[0]["choices"] == ["approve", "veto"]
    assert [r["adapter"] for r in b.requests] == ["curator", "curator", "contract", "contract"]
    assert b.meter.total.calls == 4


def test_stage_counts_sum_and_serialise():
    row = StageCounts()
    assert row.as_dict()["fallback_rate"] is None  # never asked: no rate to show
    for outcome in ("used", "used", "no_reply", "unparseable"):
        row.record(outcome)
    assert row.as_dict() == {
        "asked": 4,
        "used": 2,
        "fallbacks": 2,
        "fallback_rate": 0.5,
        "no_reply": 1,
        "unparseable": 1,
    }
    a, b = LLMCounts(), LLMCounts()
    a.record("curator", "used")
    b.record("curator", "no_reply")
    b.literals_accepted, b.literals_rejected = 2, 3
    total = a + b
    assert list(total.stages) == list(LLM_STAGES)
    assert (total["curator"].asked, total["curator"].fallbacks) == (2, 1)
    assert total.as_dict()["contract_literals"] == {"accepted": 2, "rejected": 3}
    assert a["curator"].asked == 1  # summing leaves the parts alone
    assert json.loads(json.dumps(total.as_dict())) == total.as_dict()


def test_choose_and_ask_json_count_when_bound():
    replies = ['"approve".', "maybe", "", '{"add": ["x"]}', "no json", "  "]
    b = ScriptedBackend(replies)
    counts = LLMCounts()
    curator = stage_model(b, DEFAULT_ADAPTERS, "curator", counts)
    contract = stage_model(b, DEFAULT_ADAPTERS, "contract", counts)
    assert [choose(curator, [], ["approve", "veto"], function="curator") for _ in range(3)] == [
        "approve",
        None,
        None,
    ]
    assert [ask_json(contract, [], function="contract") for _ in range(3)] == [
        {"add": ["x"]},
        None,
        None,
    ]
    assert counts["curator"].as_dict() == {
        "asked": 3,
        "used": 1,
        "fallbacks": 2,
        "fallback_rate": 0.666667,
        "no_reply": 1,
        "unparseable": 1,
    }
    assert (counts["contract"].used, counts["contract"].unparseable) == (1, 1)
    assert counts["contract"].no_reply == 1  # whitespace only is no reply
    assert [r["adapter"] for r in b.requests] == ["curator"] * 3 + ["contract"] * 3
    # ``stage`` picks the row; an object ``accept`` rejects is unusable
    writer = stage_model(
        ScriptedBackend(['{"a": 1}', '{"a": 2}']), DEFAULT_ADAPTERS, "contract", counts
    )
    wants_a_one = {"function": "contract", "stage": "protocol", "accept": lambda r: r["a"] == 1}
    assert ask_json(writer, [], **wants_a_one) == {"a": 1}
    assert ask_json(writer, [], **wants_a_one) is None
    assert counts["protocol"].used == 1
    assert counts["protocol"].unparseable == 1
    # a bare backend asks without counting
    assert choose(ScriptedBackend(["veto"]), [], ["approve", "veto"], function="curator") == "veto"
    assert counts["curator"].asked == 3


def test_update_report_summary_shows_llm_counts():
    report = UpdateReport(update=1)
    report.llm.record("segmentation", "unparseable")
    summary = report.summary()
    assert set(summary["llm"]) == {*LLM_STAGES, "contract_literals"}
    assert summary["llm"]["segmentation"]["fallback_rate"] == 1.0
    assert summary["llm"]["curator"]["asked"] == 0


def test_consensus_drops_infrequent_effects_and_verifies():
    pool = [
        inst("e1", 0, ["a", "b"]),
        inst("e2", 0, ["a", "b", "noise"]),
        inst("e3", 0, ["a", "b"]),
        inst("e4", 0, ["a"], ["c"]),
    ]
    contract = consensus(pool, ContractConfig())
    assert (contract.add, contract.delete, contract.support) == (("a", "b"), (), 4)
    # e4 shows 1 of 2 literals (< 70%): 3 of 4 instances pass
    assert contract.pass_rate == 0.75
    assert consensus(pool[:2], ContractConfig()) is None  # below min_support
    assert pass_rate(EffectContract(("a", "z")), pool, 0.7) == 0.0


def test_refine_bumps_version_and_logs():
    bank = SkillBank(updates=2)
    s = skill_with(bank, [inst(f"e{i}", 0, ["a", "b"]) for i in range(4)], add=["a"])
    assert learn_contracts(bank, [s], ContractConfig()) == [s.skill_id]
    assert s.contract.add == ("a", "b") and s.version == 2
    assert s.history[0].add == ("a",) and s.history[0].version == 1
    m = bank.history[-1]
    assert (m.op, m.skills, m.evidence["after"]) == ("refine", (s.skill_id,), ["+a", "+b"])
    assert learn_contracts(bank, [s], ContractConfig()) == []  # unchanged: no new version


def test_llm_summariser_accepted_only_where_supported():
    bank = SkillBank()
    pool = [inst(f"e{i}", 0, ["a"] + (["b"] if i < 2 else [])) for i in range(4)]
    s = skill_with(bank, pool, add=["a"])
    reply = '{"add": ["b", "invented"], "delete": []}'
    learn_contracts(bank, [s], ContractConfig(), summariser=ScriptedBackend([reply]))
    # "b" is observed in 2/4 >= 0.4 and the enriched contract still verifies (2 of 4 show both
    # literals... below 0.7), so the enrichment is rejected and the consensus stays
    assert s.contract.add == ("a",)
    pool = [inst(f"e{i}", 0, ["a"] + (["b"] if i < 3 else [])) for i in range(4)]
    s2 = skill_with(bank, pool, add=["a"])
    learn_contracts(
        bank, [s2], ContractConfig(min_frequency=0.9), summariser=ScriptedBackend([reply])
    )
    assert s2.contract.add == ("a", "b")  # 3/4 observed, passes 0.75; "invented" never seen
    assert bank.history[-1].reason.endswith("(consensus+llm)")


def test_materialise_needs_support_episodes_and_consistency():
    bank = SkillBank(updates=1)
    bank.buffer = [
        inst("e1", 0, ["x", "y"]),
        inst("e1", 5, ["x", "y"]),
        inst("e2", 0, ["x", "y", "n"]),
        inst("e3", 0, ["q"]),
        inst("e3", 9, ["q"]),
        inst("e3", 20, ["q"]),
    ]
    done = maintain(bank, MaintenanceConfig(), ContractConfig())
    assert done["materialise"] == ["S0001"]
    skill = bank.skills["S0001"]
    assert skill.contract.add == ("x", "y") and len(skill.instances) == 3
    assert skill.name == "gain_x+gain_y" and skill.category == "BUILD"
    # the "q" group has support 3 but a single episode: it stays buffered
    assert [i.add for i in bank.buffer] == [("q",)] * 3
    assert bank.history[-1].op == "materialise" and bank.history[-1].evidence["episodes"] == 2


def test_buffer_ttl_drops_old_segments():
    bank = SkillBank(updates=7)
    bank.buffer = [inst("e1", 0, ["q"], update=1), inst("e2", 0, ["q"], update=6)]
    maintain(bank, MaintenanceConfig(buffer_ttl=5), ContractConfig())
    assert [i.update for i in bank.buffer] == [6]


def test_merge_near_duplicates():
    bank = SkillBank(updates=1)
    a = skill_with(bank, [inst(f"a{i}", 0, ["x", "y"]) for i in range(5)], add=["x", "y"])
    b = skill_with(bank, [inst(f"b{i}", 0, ["x", "y"]) for i in range(3)], add=["x", "y"])
    c = skill_with(bank, [inst(f"c{i}", 0, ["z"]) for i in range(3)], add=["z"])
    done = maintain(bank, MaintenanceConfig(), ContractConfig())
    assert done["merge"] == [b.skill_id]
    assert (b.status, b.parent, len(a.instances), c.status) == ("merged", a.skill_id, 8, "active")
    assert bank.history[-1].op == "merge" and bank.history[-1].evidence["jaccard"] == 1.0


def test_split_inconsistent_skill():
    bank = SkillBank(updates=1)
    mixed = [inst(f"p{i}", 0, ["x"]) for i in range(4)] + [
        inst(f"q{i}", 0, ["z"]) for i in range(4)
    ]
    s = skill_with(bank, mixed, add=["x", "z"])
    done = maintain(bank, MaintenanceConfig(), ContractConfig())
    assert done["split"] == [s.skill_id] and s.status == "split"
    children = [k for k in bank.skills.values() if k.parent == s.skill_id]
    assert sorted(k.contract.add for k in children) == [("x",), ("z",)]
    assert all(len(k.instances) == 4 and k.active for k in children)


def test_retire_unused_skill():
    bank = SkillBank(updates=5)
    old = skill_with(bank, [inst("e", 0, ["x"])], add=["x"])
    old.last_used = 1
    fresh = skill_with(bank, [inst("f", 0, ["y"])], add=["y"])
    done = maintain(bank, MaintenanceConfig(retire_after=3), ContractConfig())
    assert done["retire"] == [old.skill_id] and old.status == "retired" and fresh.active


def test_retire_unsupported_skill():
    bank = SkillBank(updates=1)
    s = skill_with(
        bank, [inst(f"e{i}", 0, ["x"] if i == 0 else ["q"]) for i in range(4)], add=["x"]
    )
    done = maintain(bank, MaintenanceConfig(), ContractConfig())
    assert done["retire"] == [s.skill_id] and s.status == "retired"
    assert bank.history[-1].reason == "unsupported: contract verifies on 0.25 of its instances"


def test_curator_can_veto():
    bank = SkillBank(updates=5)
    old = skill_with(bank, [inst("e", 0, ["x"])], add=["x"])
    old.last_used = 1
    curator = ScriptedBackend(["veto"])
    maintain(bank, MaintenanceConfig(), ContractConfig(), curator=curator)
    assert old.active and bank.history[-1].op == "veto"
    assert curator.requests[0]["adapter"] == "curator"
    assert "retire" in curator.requests[0]["messages"][0]["content"]


def test_curator_unparseable_reply_vetoes_and_is_counted():
    bank = SkillBank(updates=5)
    old = skill_with(bank, [inst("e", 0, ["x"])], add=["x"])
    old.last_used = 1
    bank.buffer = [inst(f"b{i}", 0, ["y"]) for i in range(3)]  # would materialise
    before = bank.to_dict()
    counts = LLMCounts()
    curator = stage_model(ScriptedBackend(["hmm", ""]), DEFAULT_ADAPTERS, "curator", counts)
    done = maintain(bank, MaintenanceConfig(), ContractConfig(), curator=curator)
    assert done == {"materialise": [], "merge": [], "split": [], "retire": []}
    assert [(m.op, m.reason) for m in bank.history] == [
        ("veto", "curator reply unusable, treated as a veto of materialise: "
                 "buffered segments agree on their effects"),
        ("veto", "curator reply unusable, treated as a veto of retire: unused for 4 updates"),
    ]  # fmt: skip
    assert {k: v for k, v in bank.to_dict().items() if k != "history"} == {
        k: v for k, v in before.items() if k != "history"
    }
    assert (counts["curator"].asked, counts["curator"].unparseable) == (2, 1)
    assert counts["curator"].no_reply == 1


def test_cluster_is_deterministic_and_groups_similar():
    items = [inst("a", 0, ["x", "y"]), inst("b", 0, ["x", "y", "n"]), inst("c", 0, ["z"])]
    groups = cluster(items, 0.5)
    assert [[i.episode_id for i in g] for g in groups] == [["a", "b"], ["c"]]
    assert cluster(list(reversed(items)), 0.5)[0][0].episode_id == "a"


def test_protocol_writer_used_only_when_well_formed():
    bank = SkillBank()
    s = skill_with(bank, [inst(f"e{i}", 0, ["x"]) for i in range(3)], add=["x"])
    good = (
        '{"summary": "Make x.", "preconditions": ["ready"], "plan": ["press up"], '
        '"success_criteria": ["x"], "abort_criteria": []}'
    )
    proto = write_protocol(s, ScriptedBackend([good]))
    assert (proto.source, proto.summary, proto.plan, proto.expected_duration) == (
        "llm",
        "Make x.",
        ("press up",),
        5,
    )
    fallback = write_protocol(s, ScriptedBackend(['{"summary": "x", "plan": "not a list"}']))
    assert fallback.source == "template" and fallback.preconditions == ("ready",)


def test_storage_round_trip(tmp_path: Path):
    bank = SkillBank(game="2048", updates=1)
    s = skill_with(bank, [inst("e1", 0, ["x"]), inst("e2", 3, ["x"], ["y"])], add=["x"])
    s.protocol = write_protocol(s)
    bank.buffer = [inst("e3", 0, ["q"])]
    bank.log("materialise", (s.skill_id,), "test", support=2)
    path = bank.save(tmp_path / "bank.json")
    again = SkillBank.load(path)
    assert again.to_dict() == bank.to_dict()
    assert again.skills[s.skill_id].instances[1].delete == ("y",)
    assert [p.name for p in tmp_path.iterdir()] == ["bank.json"]  # no temporary left


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: "{not json", "corrupt JSON"),
        (lambda d: {**d, "schema_version": 99}, "newer than this cosplay understands"),
        (
            lambda d: {
                **d,
                "skills": [
                    {**d["skills"][0], "contract": {**d["skills"][0]["contract"], "add": [1]}}
                ],
            },
            "bank.skills[0].contract.add: expected a list of strings",
        ),
        (lambda d: {**d, "skills": [{**d["skills"][0], "status": "zombie"}]}, "status"),
        (lambda d: {k: v for k, v in d.items() if k != "history"}, "bank.history: missing"),
        (lambda d: {**d, "skills": d["skills"] * 2}, "duplicate id"),
        (lambda d: {**d, "buffer": [{**d["skills"][0]["instances"][0], "end": -1}]}, "start < end"),
        (lambda d: [], "top level: expected an object"),
    ],
)
def test_corrupt_files_raise_clear_errors(tmp_path: Path, mutate, message):
    bank = SkillBank(game="g")
    skill_with(bank, [inst("e1", 0, ["x"])], add=["x"])
    data = mutate(bank.to_dict())
    path = tmp_path / "bank.json"
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    with pytest.raises(BankFormatError, match=message.replace("[", r"\[").replace("]", r"\]")):
        SkillBank.load(path)


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: {**d, "updates": True}, "bank.updates: expected int, got bool"),
        (lambda d: {**d, "next_id": "3"}, "bank.next_id: expected int, got str"),
        (
            lambda d: {**d, "skills": [{**d["skills"][0], "contract": {"add": ["x", 2]}}]},
            "bank.skills[0].contract.add: expected a list of strings (item [1] is int) "
            "(and 3 more)",
        ),
        (
            lambda d: {**d, "skills": [{**d["skills"][0], "status": "zombie"}]},
            "bank.skills[0].status: 'zombie' is not one of ('active', 'retired', 'merged', "
            "'split')",
        ),
        (
            lambda d: {**d, "buffer": [{**d["skills"][0]["instances"][0], "actions": {"a": 1.5}}]},
            "bank.buffer[0].actions: expected an object of integer counts",
        ),
        (lambda d: {**d, "skills": [[]]}, "bank.skills[0]: expected an object, got list"),
        (lambda d: {**d, "schema_version": 0}, "bank.schema_version: 0 is not a valid version"),
    ],
)
def test_schema_errors_name_the_field_and_what_it_takes(mutate, message):
    bank = SkillBank(game="g")
    skill_with(bank, [inst("e1", 0, ["x"])], add=["x"])
    with pytest.raises(BankFormatError) as info:
        SkillBank.from_dict(mutate(json.loads(json.dumps(bank.to_dict()))))
    assert str(info.value) == message


def test_schema_takes_integers_for_numbers_and_ignores_unknown_keys():
    bank = SkillBank(game="g")
    skill_with(bank, [inst("e1", 0, ["x"])], add=["x"])
    data = json.loads(json.dumps(bank.to_dict()))
    data["skills"][0]["contract"]["pass_rate"] = 1
    data["later_field"] = {"anything": True}
    loaded = SkillBank.from_dict(data)
    assert loaded.skills["S0001"].contract.pass_rate == 1.0
    assert isinstance(loaded.skills["S0001"].contract.pass_rate, float)


def test_gini_and_reusability():
    assert gini([]) == 0.0 and gini([3, 3, 3]) == 0.0
    assert gini([0, 0, 0, 12]) == pytest.approx(0.75)
    assert gini([1, 2, 3]) == pytest.approx(2 / 9)
    bank = SkillBank(game="g")
    skill_with(bank, [inst("e1", 0, ["x"]), inst("e2", 0, ["x"]), inst("e2", 9, ["x"])], add=["x"])
    skill_with(bank, [inst("e3", 0, ["y"])], add=["y"], delete=["z"])
    row = reusability(bank)
    assert row == {
        "game": "g",
        "skills": 2,
        "categories": 1,
        "mean_clauses": 1.5,
        "sub_episodes": 4,
        "max_instances": 3,
        "mean_instances": 2.0,
        "gini": 0.25,
        "mean_versions": 1.0,
        "mean_episodes": 1.5,
    }
