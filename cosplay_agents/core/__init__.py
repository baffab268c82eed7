"""The ground floor of cosplay_agents: the contracts every layer above shares, and nothing else.

- :mod:`.policy`: the :class:`Policy` protocol and the seeded :class:`RandomPolicy`.
- :mod:`.chat`: the one chat protocol (:class:`ChatBackend`, :class:`ChatResult`, messages,
  usage, errors, :class:`GroupSampler`); :mod:`.replies`: the one choice matcher and JSON
  reader; :mod:`.loops`: closing LLM clients with the event loop that owns them.
- :mod:`.adapters`: function -> LoRA adapter name (:class:`AdapterMap`).
- :mod:`.records`: the typed, versioned :class:`DecisionRecord`.
- :mod:`.trajectory`: episode steps and their MCAP files; :mod:`.atomic`: atomic writes.
- :mod:`.seeding`: :func:`derive_seed` and the one seed-list syntax.

It imports nothing from the packages above it (baselines, llm, skills, decision, training,
harness), only ``cosplay_envs`` and light dependencies, so any of them can build on it.
"""

from cosplay_agents.core.adapters import (
    BANK_FUNCTIONS,
    DECISION_FUNCTIONS,
    DEFAULT_ADAPTERS,
    FUNCTIONS,
    AdapterMap,
)
from cosplay_agents.core.atomic import atomic_path, write_bytes_atomic, write_text_atomic
from cosplay_agents.core.chat import (
    AuthenticationError,
    BackendError,
    BackendTimeout,
    ChatBackend,
    ChatResult,
    GroupSampler,
    Message,
    ModelNotFoundError,
    Usage,
    UsageMeter,
)
from cosplay_agents.core.policy import Policy, RandomPolicy, legal_action_ids
from cosplay_agents.core.records import (
    DECISION_SCHEMA,
    CallRecord,
    DecisionRecord,
    RecordSchemaError,
    SampledTokens,
)
from cosplay_agents.core.replies import match_choice, parse_json_object
from cosplay_agents.core.seeding import derive_seed, parse_seeds
from cosplay_agents.core.trajectory import Step, Trajectory, read_mcap, write_mcap

__all__ = [
    "BANK_FUNCTIONS",
    "DECISION_FUNCTIONS",
    "DECISION_SCHEMA",
    "DEFAULT_ADAPTERS",
    "FUNCTIONS",
    "AdapterMap",
    "AuthenticationError",
    "BackendError",
    "BackendTimeout",
    "CallRecord",
    "ChatBackend",
    "ChatResult",
    "DecisionRecord",
    "GroupSampler",
    "Message",
    "ModelNotFoundError",
    "Policy",
    "RandomPolicy",
    "RecordSchemaError",
    "SampledTokens",
    "Step",
    "Trajectory",
    "Usage",
    "UsageMeter",
    "atomic_path",
    "derive_seed",
    "legal_action_ids",
    "match_choice",
    "parse_json_object",
    "parse_seeds",
    "read_mcap",
    "write_mcap",
    "write_bytes_atomic",
    "write_text_atomic",
]
