"""The skill-bank agent's LLM stages, driven by real backends of the one chat protocol.

Each stage (segment re-ranking, contract literals, protocol prose, curator approval) talks to
the fake OpenAI-compatible server over HTTP with a valid scripted reply, and the test checks
that the stage acted on the reply (not on its deterministic fallback) and asked for the
adapter the pipeline's adapter map names. The choice stages also run on the local
transformers backend with a tiny random model, whose log-likelihood choice the stage follows.
"""

from __future__ import annotations

import json

import pytest

from cosplay_agents.core.adapters import AdapterMap
from cosplay_agents.core.trajectory import Step, Trajectory
from cosplay_agents.llm.factory import make_backend
from cosplay_agents.skills import EffectContract, Instance, SegmentationConfig, Skill, SkillBank
from cosplay_agents.skills.contracts import ContractConfig, learn_contracts
from cosplay_agents.skills.effects import sequences
from cosplay_agents.skills.llm_hooks import stage_model
from cosplay_agents.skills.maintenance import MaintenanceConfig, maintain
from cosplay_agents.skills.pipeline import SkillBankAgent
from cosplay_agents.skills.protocol_text import write_protocol
from cosplay_agents.skills.segmentation import NEW, SkillIndex, segment_sequence

ADAPTERS = ("fake-model", "skill_retrieval", "action_taking", "segmentation", "contract", "curator")


def _fake(script, models=ADAPTERS):
    return make_backend("fake", script=script, models=list(models))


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
    from cosplay_agents.training.models import tiny_causal_lm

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
