"""Co-evolution training: the five adapter rewards, LoRA adapters, GRPO, cold-start SFT, the loop.

The package is split by job: :mod:`.optim` (GRPO, SFT, the LoRA adapters, checkpoints),
:mod:`.credit` (rewards and GRPO groups), :mod:`.rollout` (collecting experience) and
:mod:`.evaluate` (ablations, retention), with the loop and its config here. Importing it is
cheap: torch, transformers and peft are imported only by the modules that need them (those of
:mod:`.optim`, and :mod:`.loop`), so the rewards can be used and tested without the ``train``
extra.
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
