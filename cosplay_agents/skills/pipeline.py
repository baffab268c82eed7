"""The skill-bank agent: the four stages run over a batch of trajectories.

:meth:`SkillBankAgent.update` is the paper's ``B(u+1) = Phi_S(B(u), D(u+1))``: every seat
sequence of the new trajectories is decoded against the current bank (boundary proposal, then
segmentation), the decoded segments become instances of their skills or enter the new-skill
buffer, contracts are relearned and verified for the skills that gained evidence, and the bank
is maintained (materialise, merge, split, retire). Protocols of changed skills are rewritten.

Re-decoding an episode already in the bank replaces its earlier segments, so passing the
accumulated rollout set again (as the co-evolution loop does) never double-counts evidence.
Everything is deterministic without an LLM; the optional backends are a segment re-ranker, a
contract summariser, a protocol writer and a curator, all through
:class:`~cosplay_agents.core.chat.ChatBackend`; what each of their asks came to (used, or
replaced by a rule) is counted in the update's report.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from typing import Any

from cosplay_agents.core.adapters import DEFAULT_ADAPTERS, AdapterMap
from cosplay_agents.core.chat import ChatBackend, GroupSampler
from cosplay_agents.core.trajectory import Trajectory
from cosplay_agents.skills.bank import GrowthPoint, Instance, SkillBank
from cosplay_agents.skills.boundaries import BoundaryConfig, propose_boundaries
from cosplay_agents.skills.contracts import ContractConfig, learn_contracts
from cosplay_agents.skills.effects import SeatSequence, sequences
from cosplay_agents.skills.llm_hooks import LLMCounts, StageModel, stage_model
from cosplay_agents.skills.maintenance import MaintenanceConfig, maintain
from cosplay_agents.skills.protocol_text import skill_category, skill_name, write_protocol
from cosplay_agents.skills.segmentation import NEW, Segment, SegmentationConfig, SkillIndex
from cosplay_agents.skills.segmentation import segment_sequence as _decode

__all__ = ["SequenceReport", "SkillBankAgent", "UpdateReport"]


@dataclass(frozen=True)
class SequenceReport:
    """How one seat sequence was decoded.

    Attributes:
        episode_id: the sequence's episode id (``episode/seat`` in multi-seat games).
        candidates: stage-1 boundary candidates (step indices).
        segments: decoded segments; ``final_labels`` holds their labels after maintenance
            (a "new" segment that materialised a skill gets that skill's id).
        final_labels: label per segment after the update.
    """

    episode_id: str
    candidates: tuple[int, ...]
    segments: tuple[Segment, ...]
    final_labels: tuple[str, ...]

    def step_labels(self) -> list[str]:
        """The final label of every step, in order."""
        out: list[str] = []
        for seg, label in zip(self.segments, self.final_labels, strict=True):
            out.extend([label] * (seg.end - seg.start))
        return out


@dataclass
class UpdateReport:
    """What one bank update did.

    Attributes:
        update: the bank's update number after this update.
        sequences: how each seat sequence was decoded.
        refined: skills whose contract was refined.
        operations: maintenance op -> skill ids touched.
        growth: the bank's growth point after the update.
        llm: what the LLM stages' asks came to in this update (used, or which fallback), so a
            rule standing in for a model is always visible next to the result.
    """

    update: int
    sequences: list[SequenceReport] = field(default_factory=list)
    refined: list[str] = field(default_factory=list)
    operations: dict[str, list[str]] = field(default_factory=dict)
    growth: GrowthPoint | None = None
    llm: LLMCounts = field(default_factory=LLMCounts)

    def summary(self) -> dict[str, Any]:
        """Counts for logs and the harness report (JSON-safe)."""
        segs = [s for r in self.sequences for s in r.segments]
        return {
            "update": self.update,
            "sequences": len(self.sequences),
            "segments": len(segs),
            "new_segments": sum(1 for s in segs if s.label == NEW),
            "refined": len(self.refined),
            **{op: len(ids) for op, ids in self.operations.items()},
            "growth": asdict(self.growth) if self.growth else None,
            "llm": self.llm.as_dict(),
        }


class SkillBankAgent:
    """Discovers, verifies and maintains the skills of one bank from trajectories.

    Args:
        bank: the bank to update in place (a fresh one if omitted).
        boundary: stage-1 settings.
        segmentation: stage-2 settings.
        contracts: stage-3 settings.
        maintenance: stage-4 settings.
        reranker: optional LLM re-ranking low-margin segment labels (function
            ``segmentation``).
        summariser: optional LLM proposing contract literals (function ``contract``).
        protocol_writer: optional LLM writing protocol prose (function ``contract``).
        curator: optional LLM approving or vetoing each mutation (function ``curator``).
        adapters: which adapter serves each function (default: one per function).

    Each LLM is any :class:`~cosplay_agents.core.chat.ChatBackend` (an OpenAI-compatible
    server, the local model, the fake server) or training's group sampler. Every ask an
    :meth:`update` makes is counted in its report's ``llm`` (a counter given on a
    :class:`~cosplay_agents.skills.llm_hooks.StageModel` is replaced by the update's own).
    """

    def __init__(
        self,
        bank: SkillBank | None = None,
        *,
        boundary: BoundaryConfig | None = None,
        segmentation: SegmentationConfig | None = None,
        contracts: ContractConfig | None = None,
        maintenance: MaintenanceConfig | None = None,
        reranker: ChatBackend | GroupSampler | None = None,
        summariser: ChatBackend | GroupSampler | None = None,
        protocol_writer: ChatBackend | GroupSampler | None = None,
        curator: ChatBackend | GroupSampler | None = None,
        adapters: AdapterMap = DEFAULT_ADAPTERS,
    ) -> None:
        self.bank = bank if bank is not None else SkillBank()
        self.boundary = boundary or BoundaryConfig()
        self.segmentation = segmentation or SegmentationConfig()
        self.contracts = contracts or ContractConfig()
        self.maintenance = maintenance or MaintenanceConfig()
        self.adapters = adapters
        self.reranker = stage_model(reranker, adapters, "segmentation")
        self.summariser = stage_model(summariser, adapters, "contract")
        self.protocol_writer = stage_model(protocol_writer, adapters, "contract")
        self.curator = stage_model(curator, adapters, "curator")

    def decode(
        self, seq: SeatSequence, index: SkillIndex | None = None, llm: LLMCounts | None = None
    ) -> SequenceReport:
        """Stages 1 and 2 on one sequence against the current bank (the bank is not changed).

        Re-ranking asks are counted in ``llm`` when it is given.
        """
        index = index or SkillIndex(self.bank.active_skills(), self.segmentation)
        cands, flicker = propose_boundaries(seq, self.boundary)
        reranker = _counting(self.reranker, llm)
        segs = _decode(seq, cands, index, flicker, self.segmentation, reranker)
        return SequenceReport(
            seq.episode_id, tuple(c.t for c in cands), tuple(segs), tuple(s.label for s in segs)
        )

    def update(self, trajectories: Iterable[Trajectory]) -> UpdateReport:
        """Run the four stages over ``trajectories`` and return what changed."""
        bank = self.bank
        bank.updates += 1
        report = UpdateReport(update=bank.updates)
        llm = report.llm
        seqs = sequences(trajectories)
        if seqs and not bank.game:
            bank.game = seqs[0].game
        self._forget({s.episode_id for s in seqs})
        index = SkillIndex(bank.active_skills(), self.segmentation)
        touched: dict[str, None] = {}
        for seq in seqs:
            decoded = self.decode(seq, index, llm)
            report.sequences.append(decoded)
            for seg in decoded.segments:
                inst = _instance(seq.episode_id, seg, bank.updates)
                if seg.label == NEW:
                    bank.buffer.append(inst)
                else:
                    skill = bank.skills[seg.label]
                    skill.instances.append(inst)
                    skill.last_used = bank.updates
                    touched[skill.skill_id] = None
        touched_skills = [bank.skills[k] for k in touched]
        summariser = _counting(self.summariser, llm)
        report.refined = learn_contracts(bank, touched_skills, self.contracts, summariser)
        before = {k for k, s in bank.skills.items() if s.active}
        curator = _counting(self.curator, llm)
        report.operations = maintain(bank, self.maintenance, self.contracts, curator)
        changed = set(report.refined) | {k for k, s in bank.skills.items() if s.active} - before
        changed |= set(touched)
        writer = _counting(self.protocol_writer, llm)
        for key in sorted(changed):
            skill = bank.skills[key]
            if skill.active:
                skill.name = skill_name(skill.contract)
                skill.category = skill_category(skill)
                skill.protocol = write_protocol(skill, writer)
        report.sequences = [self._relabel(r) for r in report.sequences]
        report.growth = self._growth()
        bank.growth.append(report.growth)
        return report

    def _forget(self, episodes: set[str]) -> None:
        """Drop earlier evidence from episodes that are decoded again in this update."""
        for skill in self.bank.skills.values():
            if any(i.episode_id in episodes for i in skill.instances):
                skill.instances = [i for i in skill.instances if i.episode_id not in episodes]
        self.bank.buffer = [i for i in self.bank.buffer if i.episode_id not in episodes]

    def _relabel(self, rep: SequenceReport) -> SequenceReport:
        """Final labels: the skill that now holds each segment (after materialise / merge)."""
        owner: dict[tuple[str, int, int], str] = {}
        for skill in self.bank.skills.values():
            if skill.active:
                for inst in skill.instances:
                    if inst.episode_id == rep.episode_id:
                        owner[inst.key()] = skill.skill_id
        labels = tuple(owner.get((rep.episode_id, s.start, s.end), NEW) for s in rep.segments)
        return SequenceReport(rep.episode_id, rep.candidates, rep.segments, labels)

    def _growth(self) -> GrowthPoint:
        bank = self.bank
        statuses = [s.status for s in bank.skills.values()]
        return GrowthPoint(
            update=bank.updates,
            discovered=len(statuses),
            active=statuses.count("active"),
            merged=statuses.count("merged"),
            split=statuses.count("split"),
            retired=statuses.count("retired"),
        )


def _counting(model: StageModel | None, llm: LLMCounts | None) -> StageModel | None:
    """``model`` recording its asks into ``llm`` (unchanged when either is missing)."""
    return model.counting(llm) if model is not None and llm is not None else model


def _instance(episode_id: str, seg: Segment, update: int) -> Instance:
    return Instance(
        episode_id=episode_id,
        start=seg.start,
        end=seg.end,
        ret=seg.ret,
        add=seg.add,
        delete=seg.delete,
        pre=seg.pre,
        actions=dict(seg.actions),
        intention=seg.intention,
        update=update,
    )
