"""Chat backends for the cosplay agents: one protocol, an HTTP client, a local model, a fake.

- :class:`ChatBackend` (protocol.py): ``chat`` / ``achat`` take messages and return a
  :class:`ChatResult`; options ``adapter``, ``n``, ``temperature``, ``top_p``, ``max_tokens``,
  ``seed``, ``stop`` and ``choices`` (constrained choice). Usage goes to a :class:`UsageMeter`
  that the harness drains into the episode record.
- :class:`~cosplay_agents.llm.openai_backend.OpenAIBackend`: any OpenAI-compatible server.
- :class:`~cosplay_agents.llm.local_backend.LocalBackend`: transformers + PEFT adapters
  (imported lazily; needs the ``local`` extra).
- :class:`~cosplay_agents.llm.fake_server.FakeChatServer`: a scripted stdlib server for tests,
  with profiles that behave like real servers (``vllm``, ``transformers``, ``ollama``).
- :mod:`~cosplay_agents.llm.options`: choice among lettered options from one next-token
  distribution (:func:`option_logits`, :class:`PrefixCache`), which
  :meth:`LocalBackend.choose_option` plays with and the choice trainers train.
- :func:`make_backend`: ``"smollm2"``, ``"local:PATH"``, ``"openai:MODEL"``, ``"fake"``.
- :func:`apreflight`: a server's reachability, model and structured output, before a run.
- :func:`episode_ledger`: what the HTTP backends did for one episode (calls, retries, faults).

Importing this package never imports torch; the local backend does, when built.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from cosplay_agents.core.chat import (
    AuthenticationError,
    BackendError,
    BackendTimeout,
    ChatBackend,
    ChatResult,
    Message,
    ModelNotFoundError,
    OptionChoice,
    Usage,
    UsageMeter,
)
from cosplay_agents.core.replies import match_choice
from cosplay_agents.llm.factory import SPEC_FORMS, is_http_spec, make_backend
from cosplay_agents.llm.fake_profiles import PROFILES, ServerProfile
from cosplay_agents.llm.fake_server import FakeChatServer
from cosplay_agents.llm.local_backend import LocalBackend
from cosplay_agents.llm.openai_backend import (
    GENERIC_HTTP_OPTIONS,
    ModelMismatchWarning,
    OpenAIBackend,
)
from cosplay_agents.llm.options import (
    OPTION_LABELS,
    PrefixCache,
    label_token_ids,
    option_logits,
)
from cosplay_agents.llm.preflight import PreflightError, PreflightReport, apreflight
from cosplay_agents.llm.stats import episode_ledger

if TYPE_CHECKING:
    from cosplay_agents.llm.local_backend import LocalBackend
    from cosplay_agents.llm.openai_backend import OpenAIBackend

__all__ = [
    "GENERIC_HTTP_OPTIONS",
    "OPTION_LABELS",
    "PROFILES",
    "SPEC_FORMS",
    "AuthenticationError",
    "BackendError",
    "BackendTimeout",
    "ChatBackend",
    "ChatResult",
    "FakeChatServer",
    "LocalBackend",
    "Message",
    "ModelMismatchWarning",
    "ModelNotFoundError",
    "OpenAIBackend",
    "OptionChoice",
    "PreflightError",
    "PreflightReport",
    "PrefixCache",
    "ServerProfile",
    "Usage",
    "UsageMeter",
    "apreflight",
    "episode_ledger",
    "is_http_spec",
    "label_token_ids",
    "make_backend",
    "match_choice",
    "option_logits",
]


def __getattr__(name: str) -> Any:
    """Import the two heavy backends only when first named (httpx, torch stay unloaded)."""
    if name == "OpenAIBackend":
        return OpenAIBackend
    if name == "LocalBackend":
        return LocalBackend
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
