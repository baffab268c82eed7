"""The skill-bank agent's LLM stages, driven by real backends of the one chat protocol.

Each stage (segment re-ranking, contract literals, protocol prose, curator approval) talks to
the fake OpenAI-compatible server over HTTP with a valid scripted reply, and the test checks
that the stage acted on the reply (not on its deterministic fallback) and asked for the
adapter the pipeline's adapter map names. The choice stages also run on the local
transformers backend with a tiny random model, whose log-likelihood choice the stage follows.

Every ask is counted: each stage's usable, unparseable and empty replies give exact counts,
and a whole update against a model that only talks nonsense (or a sampler that declines)
counts every ask it made as a fallback.
"""

from __future__ import annotations

import copy
import json
from collections.abc import Mapping, Sequence
from typing import Any

import pytest
from skillsynth import make_trajectory

from cosplay_agents.core.adapters import DEFAULT_ADAPTERS, AdapterMap
from cosplay_agents.core.chat import ChatResult, GroupSampler, Usage, UsageMeter
from cosplay_agents.core.trajectory import Step, Trajectory
from cosplay_agents.llm.factory import make_backend
from cosplay_agents.skills import EffectContract, Instance, SegmentationConfig, Skill, SkillBank
from cosplay_agents.skills.contracts import ContractConfig, learn_contracts
from cosplay_agents.skills.effects import sequences
from cosplay_agents.skills.llm_hooks import LLM_STAGES, LLMCounts, StageCounts, stage_model
from cosplay_agents.skills.maintenance import MaintenanceConfig, maintain
from cosplay_agents.skills.pipeline import SkillBankAgent
from cosplay_agents.skills.protocol_text import write_protocol
from cosplay_agents.skills.segmentation import NEW, SkillIndex, segment_sequence

ADAPTERS = ("fake-model", "skill_retrieval", "action_taking", "segmentation", "contract", "curator")


def _fake(script, models=ADAPTERS, **options):
    return make_backend("fake", script=script, models=list(models), **options)


def _free(script):
    """A fake server whose choice replies are free text (no structured output), so a reply
    can name no option at all; a ``json_schema`` server would force it into the set."""
    return _fake(script, structured="none")


def _one(outcome: str) -> dict[str, Any]:
    """The counts row of a stage asked once, ending in ``outcome``."""
    row = StageCounts()
    row.record(outcome)
    return row.as_dict()


def _counted(backend, function: str, counts: LLMCounts):
    return stage_model(backend, DEFAULT_ADAPTERS, function, counts)


def _tied_sequence():
    """One segment whose two candidate skills score exactly alike (a re-ranking case)."""
    steps = [Step(t, "p", "", 0, "a", 0.0, {"a": False, "b": False}) for t in range(4)]
    traj = Trajectory("e", "g", 0, {"p": "x"}, steps, {"final_predicates": {"a": True, "b": True}})
    skills = [
        Skill(sid, sid, "c", contract=EffectContract((lit,), (), 3, 1.0),
              instances=[Instance(f"o{k}", 0, 4, 0.0, (lit,)) for k in range(3)])
        for sid, lit in (("S1", "a"), ("S2", "b"))
    ]  # fmt: skip
    return sequences([traj])[0], SkillIndex(skills, SegmentationConfig())


def _inst(ep: str, add: tuple[str, ...]) -> Instance:
    return Instance(ep, 0, 5, 1.0, add, (), pre=("ready",), actions={"up": 5}, intention="BUILD")


def _skill(bank: SkillBank, pool: list[Instance], add: tuple[str, ...]) -> Skill:
    sid = bank.new_skill_id()
    skill = Skill(sid, sid, "BUILD", contract=EffectContract(add, (), len(pool), 1.0),
                  instances=pool, last_used=bank.updates)  # fmt: skip
    bank.skills[sid] = skill
    return skill


def test_reranker_over_http_picks_the_scripted_label():
    seq, index = _tied_sequence()
    (plain,) = segment_sequence(seq, [], index, config=SegmentationConfig())
    assert plain.label == "S1"  # the deterministic tie-break
    backend = _fake("S2")
    try:
        (seg,) = segment_sequence(seq, [], index, config=SegmentationConfig(), reranker=backend)
        (request,) = backend.server.requests
    finally:
        backend.close()
    assert (seg.label, seg.reranked) == ("S2", True)
    assert request["body"]["model"] == "segmentation"


def test_contract_summariser_over_http_adds_a_supported_literal():
    bank = SkillBank()
    pool = [_inst(f"e{i}", ("a", "b") if i < 3 else ("a",)) for i in range(4)]
    skill = _skill(bank, pool, ("a",))
    backend = _fake(json.dumps({"add": ["b"], "delete": []}))
    try:
        learn_contracts(bank, [skill], ContractConfig(min_frequency=0.9), summariser=backend)
        models = [r["body"]["model"] for r in backend.server.requests]
    finally:
        backend.close()
    assert skill.contract.add == ("a", "b")  # consensus alone (0.9) keeps only "a"
    assert bank.history[-1].reason.endswith("(consensus+llm)")
    assert models == ["contract"]


def test_protocol_writer_over_http_writes_the_protocol():
    bank = SkillBank()
    skill = _skill(bank, [_inst(f"e{i}", ("x",)) for i in range(3)], ("x",))
    reply = {"summary": "Make x.", "preconditions": ["ready"], "plan": ["press up"],
             "success_criteria": ["x"], "abort_criteria": []}  # fmt: skip
    backend = _fake(json.dumps(reply))
    try:
        protocol = write_protocol(skill, backend)
    finally:
        backend.close()
    assert (protocol.source, protocol.summary, protocol.plan) == ("llm", "Make x.", ("press up",))


def test_curator_over_http_vetoes_a_retirement():
    bank = SkillBank(updates=5)
    old = _skill(bank, [_inst("e", ("x",))], ("x",))
    old.last_used = 1
    backend = _fake("veto")
    try:
        maintain(bank, MaintenanceConfig(), ContractConfig(), curator=backend)
        body = backend.server.requests[0]["body"]
    finally:
        backend.close()
    assert old.active and bank.history[-1].op == "veto"  # without the curator: retired
    assert body["model"] == "curator"


def test_pipeline_asks_the_adapters_its_map_names():
    seq, index = _tied_sequence()
    merged = AdapterMap.merged("bank")
    backend = _fake("S2", models=("fake-model", "bank"))
    bank = SkillBank(skills={s.skill_id: s for s in index.skills})
    agent = SkillBankAgent(bank, reranker=backend, adapters=merged)
    try:
        report = agent.decode(seq)
        models = {r["body"]["model"] for r in backend.server.requests}
    finally:
        backend.close()
    reranked = [s.label for s in report.segments if s.reranked]
    assert reranked and set(reranked) == {"S2"} and models == {"bank"}


class Tap:
    """A real backend, with every result it returned kept for the test to compare against."""

    def __init__(self, backend) -> None:
        self.backend, self.name, self.meter, self.results = backend, "tap", backend.meter, []

    def chat(self, messages, **options):
        result = self.backend.chat(messages, **options)
        self.results.append(result)
        return result

    async def achat(self, messages, **options):
        return self.chat(messages, **options)

    def close(self) -> None:
        pass


#: The tiny model serves no adapters: every bank function asks the base model.
BASE_ONLY = AdapterMap.from_mapping(dict.fromkeys(("segmentation", "contract", "curator")))


@pytest.fixture(scope="module")
def tiny_local(tmp_path_factory):
    pytest.importorskip("torch")
    from cosplay_agents.llm.local_backend import LocalBackend
    from cosplay_agents.training.optim.models import tiny_causal_lm

    model, tokenizer = tiny_causal_lm(seed=3)
    folder = tmp_path_factory.mktemp("tiny-stage-model")
    model.save_pretrained(folder)
    tokenizer.save_pretrained(folder)
    backend = LocalBackend(folder, seed=0)
    yield backend
    backend.close()


@pytest.mark.local
def test_reranker_on_the_local_model_follows_its_loglik_choice(tiny_local):
    seq, index = _tied_sequence()
    tap = Tap(tiny_local)
    (seg,) = segment_sequence(
        seq, [], index, config=SegmentationConfig(),
        reranker=stage_model(tap, BASE_ONLY, "segmentation"),
    )  # fmt: skip
    (result,) = tap.results
    assert result.constraint == "loglik" and result.choice in ("S1", "S2", NEW)
    assert seg.label == result.choice  # the stage acted on the model's choice
    assert seg.reranked == (result.choice != "S1")


@pytest.mark.local
def test_curator_on_the_local_model_acts_on_its_verdict(tiny_local):
    bank = SkillBank(updates=5)
    old = _skill(bank, [_inst("e", ("x",))], ("x",))
    old.last_used = 1
    tap = Tap(tiny_local)
    curator = stage_model(tap, BASE_ONLY, "curator")
    maintain(bank, MaintenanceConfig(), ContractConfig(), curator=curator)
    (result,) = tap.results
    assert result.constraint == "loglik" and result.choice in ("approve", "veto")
    assert old.active == (result.choice == "veto")
    assert (bank.history[-1].op == "veto") == (result.choice == "veto")


@pytest.mark.parametrize(
    ("reply", "outcome", "label"),
    [
        ("S2", "used", "S2"),
        ("S1", "used", "S1"),  # agreeing with the decode is still the model's decision
        ("none of these", "unparseable", "S1"),
        ("", "no_reply", "S1"),
    ],
)
def test_reranker_counts_every_ask(reply, outcome, label):
    seq, index = _tied_sequence()
    counts = LLMCounts()
    backend = _free(reply)
    try:
        reranker = _counted(backend, "segmentation", counts)
        (seg,) = segment_sequence(seq, [], index, config=SegmentationConfig(), reranker=reranker)
    finally:
        backend.close()
    assert counts["segmentation"].as_dict() == _one(outcome)
    assert (seg.label, seg.reranked) == (label, label != "S1")
    assert all(counts[s].asked == 0 for s in LLM_STAGES if s != "segmentation")


@pytest.mark.parametrize(
    ("reply", "outcome", "add", "literals"),
    [
        ('{"add": ["b", "invented", 7], "delete": []}', "used", ("a", "b"), (1, 2)),
        ('{"add": ["a"], "delete": []}', "used", ("a",), (0, 0)),  # nothing beyond consensus
        ("the skill adds b", "unparseable", ("a",), (0, 0)),
        ("", "no_reply", ("a",), (0, 0)),
    ],
)
def test_summariser_counts_replies_and_literals(reply, outcome, add, literals):
    bank = SkillBank()
    pool = [_inst(f"e{i}", ("a", "b") if i < 3 else ("a",)) for i in range(4)]
    skill = _skill(bank, pool, ("a",))
    counts = LLMCounts()
    backend = _fake(reply)
    try:
        summariser = _counted(backend, "contract", counts)
        learn_contracts(bank, [skill], ContractConfig(min_frequency=0.9), summariser=summariser)
    finally:
        backend.close()
    assert skill.contract.add == add
    assert counts["contract"].as_dict() == _one(outcome)
    # "b" (3/4) enters; "invented" (never observed) and the entry 7 are rejected
    assert (counts.literals_accepted, counts.literals_rejected) == literals


def test_summariser_literals_rejected_when_the_enriched_contract_fails():
    bank = SkillBank()
    pool = [_inst(f"e{i}", ("a", "b") if i < 2 else ("a",)) for i in range(4)]
    skill = _skill(bank, pool, ("a",))
    counts = LLMCounts()
    backend = _fake(json.dumps({"add": ["b"], "delete": ["a"]}))
    try:
        learn_contracts(
            bank, [skill], ContractConfig(), summariser=_counted(backend, "contract", counts)
        )
    finally:
        backend.close()
    # "+b" is frequent enough (2/4 >= 0.4) but {a, b} verifies on 2/4 < 0.7; "-a" never seen
    assert skill.contract.add == ("a",)
    assert counts["contract"].as_dict() == _one("used")  # a JSON object came back
    assert (counts.literals_accepted, counts.literals_rejected) == (0, 2)


_PROTOCOL = {"summary": "Make x.", "preconditions": ["ready"], "plan": ["press up"],
             "success_criteria": ["x"], "abort_criteria": []}  # fmt: skip


@pytest.mark.parametrize(
    ("reply", "outcome", "source"),
    [
        (json.dumps(_PROTOCOL), "used", "llm"),
        (json.dumps({**_PROTOCOL, "plan": "press up"}), "unparseable", "template"),
        (json.dumps({**_PROTOCOL, "plan": []}), "unparseable", "template"),
        ("Make x by pressing up.", "unparseable", "template"),
        ("", "no_reply", "template"),
    ],
)
def test_protocol_writer_counts_template_fallbacks(reply, outcome, source):
    bank = SkillBank()
    skill = _skill(bank, [_inst(f"e{i}", ("x",)) for i in range(3)], ("x",))
    counts = LLMCounts()
    backend = _fake(reply)
    try:
        protocol = write_protocol(skill, _counted(backend, "contract", counts))
        (request,) = backend.server.requests
    finally:
        backend.close()
    assert protocol.source == source
    assert counts["protocol"].as_dict() == _one(outcome)
    assert counts["contract"].asked == 0  # same adapter, its own row
    assert request["body"]["model"] == "contract"


@pytest.mark.parametrize(
    ("reply", "outcome", "retired", "reason"),
    [
        ("approve", "used", True, "unused for 4 updates"),
        ("veto", "used", False, "curator vetoed retire: unused for 4 updates"),
        ("I am not sure", "unparseable", False, "curator reply unusable"),
        ("", "no_reply", False, "curator reply unusable"),
    ],
)
def test_curator_unusable_reply_is_a_counted_veto(reply, outcome, retired, reason):
    bank = SkillBank(updates=5)
    old = _skill(bank, [_inst("e", ("x",))], ("x",))
    old.last_used = 1
    before = copy.deepcopy(old)
    counts = LLMCounts()
    backend = _free(reply)
    try:
        done = maintain(
            bank, MaintenanceConfig(), ContractConfig(), _counted(backend, "curator", counts)
        )
    finally:
        backend.close()
    assert counts["curator"].as_dict() == _one(outcome)
    assert (done["retire"] == [old.skill_id], old.status == "retired") == (retired, retired)
    (logged,) = bank.history
    assert logged.op == ("retire" if retired else "veto") and logged.reason.startswith(reason)
    if not retired:
        assert old == before  # a veto leaves the skill exactly as it was


class Declining:
    """A group sampler that declines every prompt, as training's samplers do past their cap."""

    name = "declining"

    def __init__(self) -> None:
        self.meter, self.stages = UsageMeter(), []

    def sample_group(
        self,
        messages: Sequence[Mapping[str, str]],
        *,
        adapter: str | None,
        choices: Sequence[str] | None,
        context: Mapping[str, Any],
    ) -> ChatResult:
        self.stages.append(str(context.get("stage", adapter)))
        return ChatResult([], Usage(calls=0), self.name, adapter)


def _trajectories(seeds) -> list[Trajectory]:
    return [make_trajectory(s)[0] for s in seeds]


def _llm_agent(bank: SkillBank | None, llm, curator: bool) -> SkillBankAgent:
    return SkillBankAgent(
        bank, reranker=llm, summariser=llm, protocol_writer=llm, curator=llm if curator else None
    )


@pytest.mark.parametrize("kind", ["nonsense", "declining"])
def test_no_fallback_of_an_update_goes_uncounted(kind):
    """Every ask of every stage is counted, and each fallback is the deterministic answer.

    A fresh bank's first update only asks the curator (nothing to re-rank, refine or write
    yet), whose unusable verdicts veto every materialisation; a second update on a bank the
    deterministic pipeline built asks the other three stages, and ends with exactly the bank
    the deterministic pipeline gives.
    """
    first, second = _trajectories(range(6)), _trajectories(range(100, 106))
    llm = _free("nonsense") if kind == "nonsense" else Declining()
    assert isinstance(llm, GroupSampler) == (kind == "declining")
    plain = SkillBankAgent()
    plain.update(first)
    try:
        fresh = _llm_agent(None, llm, curator=True)
        vetoed = fresh.update(first)
        asked = _llm_agent(copy.deepcopy(plain.bank), llm, curator=False)
        refined = asked.update(second)
        requests = len(llm.server.requests) if kind == "nonsense" else len(llm.stages)
    finally:
        if kind == "nonsense":
            llm.close()
    plain.update(second)
    cause = "unparseable" if kind == "nonsense" else "no_reply"
    reports = (vetoed, refined)
    for stage in LLM_STAGES:
        assert sum(r.llm[stage].asked for r in reports) > 0, stage
        for r in reports:
            row = r.summary()["llm"][stage]
            assert row["fallbacks"] == row[cause] == row["asked"], (stage, row)
            assert row["used"] == 0 and row["fallback_rate"] in (None, 1.0)
    assert requests == sum(r.llm[s].asked for r in reports for s in LLM_STAGES)
    assert vetoed.llm["curator"].asked == len(fresh.bank.history) > 0
    assert not fresh.bank.skills and vetoed.operations["materialise"] == []
    assert all(
        m.op == "veto" and m.reason.startswith("curator reply unusable") for m in fresh.bank.history
    )
    assert asked.bank.to_dict() == plain.bank.to_dict()
