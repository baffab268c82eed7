"""Skill bank and skill-bank agent (COS-PLAY section 4.2).

The bank (:class:`SkillBank`) stores skills with protocols, verified effect contracts and their
supporting instances as one versioned JSON document. The agent (:class:`SkillBankAgent`)
updates it from recorded trajectories in four stages: boundary proposal, segmentation,
contract learning and verification, maintenance. :mod:`cosplay_agents.skills.stats` computes
the paper's reusability table and the bank's growth.
"""

from cosplay_agents.core.chat import ChatBackend
from cosplay_agents.skills.bank import (
    SCHEMA_VERSION,
    BankFormatError,
    EffectContract,
    GrowthPoint,
    Instance,
    Mutation,
    Skill,
    SkillBank,
    SkillProtocol,
)
from cosplay_agents.skills.boundaries import BoundaryConfig, Candidate, propose_boundaries
from cosplay_agents.skills.contracts import ContractConfig
from cosplay_agents.skills.llm_hooks import LLMCounts, StageCounts
from cosplay_agents.skills.maintenance import MaintenanceConfig
from cosplay_agents.skills.pipeline import SequenceReport, SkillBankAgent, UpdateReport
from cosplay_agents.skills.segmentation import NEW, Segment, SegmentationConfig
from cosplay_agents.skills.stats import gini, growth_table, reusability, reusability_table

__all__ = [
    "NEW",
    "SCHEMA_VERSION",
    "BankFormatError",
    "BoundaryConfig",
    "Candidate",
    "ChatBackend",
    "ContractConfig",
    "EffectContract",
    "GrowthPoint",
    "Instance",
    "LLMCounts",
    "MaintenanceConfig",
    "Mutation",
    "Segment",
    "SegmentationConfig",
    "SequenceReport",
    "Skill",
    "SkillBank",
    "SkillBankAgent",
    "SkillProtocol",
    "StageCounts",
    "UpdateReport",
    "gini",
    "growth_table",
    "propose_boundaries",
    "reusability",
    "reusability_table",
]
