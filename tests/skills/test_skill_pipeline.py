"""The four-stage pipeline on synthetic trajectories with planted skills."""

from __future__ import annotations

import json
import subprocess
import sys
from collections import Counter
from pathlib import Path

from skillsynth import EXPECTED, PLANTED, make_trajectory

from cosplay_agents.core.chat import ChatResult, Usage, UsageMeter
from cosplay_agents.core.trajectory import Step, Trajectory
from cosplay_agents.skills import NEW, SkillBank, SkillBankAgent, propose_boundaries
from cosplay_agents.skills.effects import segment_effects, sequences


def _run_two_updates(intentions: bool = True):
    agent = SkillBankAgent()
    first = [make_trajectory(s, intentions=intentions) for s in range(6)]
    agent.update([t for t, _, _ in first])
    second = [make_trajectory(s, intentions=intentions) for s in range(100, 106)]
    report = agent.update([t for t, _, _ in second])
    return agent, second, report


def _accuracy(report, planted) -> float:
    pairs: Counter[tuple[str, str]] = Counter()
    for seq, (_, labels, _) in zip(report.sequences, planted, strict=True):
        pairs.update(zip(seq.step_labels(), labels, strict=True))
    owner: dict[str, str] = {}
    for (learned, truth), _ in pairs.most_common():
        owner.setdefault(learned, truth)
    good = sum(c for (lab, truth), c in pairs.items() if lab != NEW and owner[lab] == truth)
    return good / sum(pairs.values())


def test_effects_literals_and_trends():
    add, delete = segment_effects(
        {"a": True, "n": 3, "s": "x", "gone": True}, {"a": False, "n": 5, "s": "y", "new": 1}
    )
    assert add == {"n:up", "s=y", "new=1"}
    assert delete == {"a", "s=x", "gone"}
    assert segment_effects({"n": 4}, {"n": 1}) == ({"n:down"}, frozenset())


def test_boundary_recall_within_one_step():
    hits = total = 0
    for seed in range(10):
        traj, _, bounds = make_trajectory(seed)
        cands, flicker = propose_boundaries(sequences([traj])[0])
        assert "tick" in flicker  # toggles every step
        ts = [c.t for c in cands]
        total += len(bounds)
        hits += sum(any(abs(b - t) <= 1 for t in ts) for b in bounds)
    assert hits / total >= 0.97


def test_boundary_signals_are_named():
    steps = [
        Step(0, "p", "", 0, "a", 0.0, {"k": False}, extras={"intention": "[SETUP] x"}),
        Step(1, "p", "", 0, "a", 0.0, {"k": False}, extras={"intention": "[SETUP] y"}),
        Step(
            2, "p", "", 0, "b", 0.0, {"k": True}, extras={"intention": "[CLEAR] z", "skill": "S1"}
        ),
        Step(
            3, "p", "", 0, "b", 0.0, {"k": True}, extras={"intention": "[CLEAR] z", "skill": "S1"}
        ),
    ]
    seq = sequences([Trajectory("e", "g", 0, {"p": "x"}, steps)])[0]
    cands, _ = propose_boundaries(seq)
    assert [(c.t, c.signals) for c in cands] == [(2, ("flip:k", "intention", "switch"))]
    assert cands[0].score == 1.0  # 0.25 (one flip) + 0.4 + 0.4, clipped


def test_pipeline_recovers_planted_skills():
    agent, second, report = _run_two_updates()
    # segmentation recovers the planted boundaries ...
    hits = total = 0
    for seq, (_, _, bounds) in zip(report.sequences, second, strict=True):
        cuts = {s.start for s in seq.segments}
        total += len(bounds)
        hits += sum(any(abs(b - c) <= 1 for c in cuts) for b in bounds)
    assert hits / total >= 0.9
    # ... labels >= 80% of the steps with the right skill after two updates ...
    assert _accuracy(report, second) >= 0.8
    # ... and learns exactly the planted effects as contracts.
    learned = {s.contract.literals(): s for s in agent.bank.active_skills()}
    for name, expected in EXPECTED.items():
        assert expected in learned, f"{name}: no skill with contract {sorted(expected)}"
        skill = learned[expected]
        assert skill.contract.pass_rate >= 0.9
        assert len(skill.episodes()) >= 6
        assert skill.category == PLANTED[name]["tag"]
    # the planted skills explain nearly all labelled steps
    planted_ids = {learned[e].skill_id for e in EXPECTED.values()}
    labels = [lab for seq in report.sequences for lab in seq.step_labels()]
    assert sum(lab in planted_ids for lab in labels) / len(labels) >= 0.85


def test_pipeline_works_without_intentions():
    _, second, report = _run_two_updates(intentions=False)
    assert _accuracy(report, second) >= 0.8


def test_segments_carry_confidence_and_margin():
    agent, _, report = _run_two_updates()
    segs = [s for r in report.sequences for s in r.segments if s.label != NEW]
    assert segs and all(0.0 < s.confidence <= 1.0 and s.margin > 0 for s in segs)
    assert sum(s.confidence > 0.5 for s in segs) / len(segs) > 0.9


def test_redecoding_an_episode_replaces_its_evidence():
    agent = SkillBankAgent()
    trajs = [make_trajectory(s)[0] for s in range(6)]
    agent.update(trajs)
    report = agent.update(trajs)
    keys = [i.key() for s in agent.bank.skills.values() for i in s.instances]
    keys += [i.key() for i in agent.bank.buffer]
    assert len(keys) == len(set(keys))
    # every segment of the latest decode is stored exactly once, nothing from the first one
    assert len(keys) == sum(len(r.segments) for r in report.sequences)
    assert len(agent.bank.growth) == 2


def test_protocol_is_template_from_statistics():
    agent, _, _ = _run_two_updates()
    skill = next(
        s for s in agent.bank.active_skills() if s.contract.literals() == EXPECTED["trade"]
    )
    proto = skill.protocol
    assert proto.source == "template"
    assert proto.summary.startswith("Over about ")
    assert "gold rises" in proto.summary and "wood falls" in proto.summary
    assert proto.plan[0].startswith("Play right")
    assert 5 <= proto.expected_duration <= 12
    assert "gold rises" in proto.success_criteria


_DETERMINISM = """
import json, sys
sys.path.insert(0, sys.argv[1])
from skillsynth import make_trajectory
from cosplay_agents.skills import SkillBankAgent
agent = SkillBankAgent()
agent.update([make_trajectory(s)[0] for s in range(4)])
agent.update([make_trajectory(s)[0] for s in range(50, 53)])
print(json.dumps(agent.bank.to_dict(), sort_keys=True))
"""


def test_deterministic_across_processes(tmp_path: Path):
    here = str(Path(__file__).parent)
    outs = [
        subprocess.run(
            [sys.executable, "-c", _DETERMINISM, here],
            capture_output=True,
            text=True,
            check=True,
            env={"PYTHONHASHSEED": str(seed), "PATH": ""},
        ).stdout
        for seed in (1, 2)
    ]
    assert outs[0] == outs[1]
    bank = SkillBank.from_dict(json.loads(outs[0]))
    assert bank.updates == 2 and bank.active_skills()


class _Answer:
    """An in-process ChatBackend that always gives the same reply and records the requests."""

    name = "answer"

    def __init__(self, reply: str) -> None:
        self.reply, self.requests, self.meter = reply, [], UsageMeter()

    def chat(self, messages, *, adapter=None, choices=None) -> ChatResult:
        self.requests.append((adapter, list(choices or [])))
        return ChatResult([self.reply], Usage(), self.name, adapter)

    async def achat(self, messages, **options) -> ChatResult:
        return self.chat(messages, **options)

    def close(self) -> None:
        pass


def test_llm_reranker_decides_low_margin_segments():
    from cosplay_agents.skills import EffectContract, Instance, SegmentationConfig, Skill
    from cosplay_agents.skills.segmentation import SkillIndex, segment_sequence

    steps = [Step(t, "p", "", 0, "a", 0.0, {"a": False, "b": False}) for t in range(4)]
    traj = Trajectory("e", "g", 0, {"p": "x"}, steps, {"final_predicates": {"a": True, "b": True}})
    seq = sequences([traj])[0]
    skills = [
        Skill(sid, sid, "c", contract=EffectContract((lit,), (), 3, 1.0),
              instances=[Instance(f"o{k}", 0, 4, 0.0, (lit,)) for k in range(3)])
        for sid, lit in (("S1", "a"), ("S2", "b"))
    ]  # fmt: skip
    cfg = SegmentationConfig()
    index = SkillIndex(skills, cfg)
    (plain,) = segment_sequence(seq, [], index, config=cfg)
    assert (plain.label, plain.margin, plain.reranked) == ("S1", 0.0, False)  # a tie: S1 by id
    backend = _Answer("S2")
    (seg,) = segment_sequence(seq, [], index, config=cfg, reranker=backend)
    assert (seg.label, seg.reranked) == ("S2", True)
    assert backend.requests == [("segmentation", ["S1", "S2", NEW])]
    (kept,) = segment_sequence(seq, [], index, config=cfg, reranker=_Answer("nonsense"))
    assert (kept.label, kept.reranked) == ("S1", False)  # unusable answer: the decode stands
