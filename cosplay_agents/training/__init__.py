"""Co-evolution training: the five adapter rewards, LoRA adapters, GRPO, cold-start SFT, the loop.

Importing this package is cheap: torch, transformers and peft are imported only by the modules
that need them (:mod:`.adapters`, :mod:`.grpo`, :mod:`.sft`, :mod:`.checkpoint`,
:mod:`.loop`), so the rewards can be used and tested without the ``train`` extra.
"""

from cosplay_agents.core.adapters import DEFAULT_ADAPTERS
from cosplay_agents.training.credit.rewards import (
    ActionTakingWeights,
    ContractInstance,
    ContractWeights,
    CuratorDecision,
    CuratorWeights,
    Reward,
    SegmentAssignment,
    SegmentationWeights,
    SkillRetrievalWeights,
    action_taking_reward,
    contract_reward,
    curator_reward,
    segmentation_reward,
    skill_retrieval_reward,
)

ADAPTER_NAMES: tuple[str, ...] = DEFAULT_ADAPTERS.names()
"""The five LoRA adapters of the default map: two of the decision agent, three of the bank's."""

__all__ = [
    "ADAPTER_NAMES",
    "ActionTakingWeights",
    "ContractInstance",
    "ContractWeights",
    "CuratorDecision",
    "CuratorWeights",
    "Reward",
    "SegmentAssignment",
    "SegmentationWeights",
    "SkillRetrievalWeights",
    "action_taking_reward",
    "contract_reward",
    "curator_reward",
    "segmentation_reward",
    "skill_retrieval_reward",
]
