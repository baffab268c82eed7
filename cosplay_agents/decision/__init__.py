"""The skill-augmented decision agent (COS-PLAY section 4.1).

:class:`SkillAgent` is a policy for all six games: it keeps a compact state summary, an
intention tag and an active skill; retrieves skills from a :class:`~cosplay_agents.skills.
SkillBank` by BM25 relevance, contract applicability and an exploration bonus; switches skills
by explicit rules; and asks a chat backend for each action, parsing replies robustly and
recording everything training needs per step. :func:`make_cosplay_agent` builds it from plain
options for the harness (agent name ``"cosplay"``).
"""

from cosplay_agents.core.adapters import DEFAULT_ADAPTERS
from cosplay_agents.decision.agent import SKILL_MODES, ChatRequest, SkillAgent
from cosplay_agents.decision.factory import (
    close_shared_backends,
    make_cosplay_agent,
    shared_backend,
)
from cosplay_agents.decision.parsing import (
    Parsed,
    parse_choice,
    parse_diplomacy_orders,
    parse_intention,
    parse_message_action,
)
from cosplay_agents.decision.retrieval import (
    BM25,
    Candidate,
    RetrievalWeights,
    Retriever,
    applicability,
)
from cosplay_agents.decision.state import (
    INTENTION_TAGS,
    StateSummary,
    rule_intention,
    summarize,
)
from cosplay_agents.decision.switching import SWITCH_REASONS, SkillTracker, SwitchConfig

__all__ = [
    "BM25",
    "DEFAULT_ADAPTERS",
    "INTENTION_TAGS",
    "SKILL_MODES",
    "SWITCH_REASONS",
    "Candidate",
    "ChatRequest",
    "Parsed",
    "RetrievalWeights",
    "Retriever",
    "SkillAgent",
    "SkillTracker",
    "StateSummary",
    "SwitchConfig",
    "applicability",
    "close_shared_backends",
    "make_cosplay_agent",
    "parse_choice",
    "parse_diplomacy_orders",
    "parse_intention",
    "parse_message_action",
    "rule_intention",
    "shared_backend",
    "summarize",
]
