"""Chat backends for the cosplay agents: one protocol, an HTTP client, a local model, a fake.

- :class:`ChatBackend` (protocol.py): ``chat`` / ``achat`` take messages and return a
  :class:`ChatResult`; options ``adapter``, ``n``, ``temperature``, ``top_p``, ``max_tokens``,
  ``seed``, ``stop`` and ``choices`` (constrained choice). Usage goes to a :class:`UsageMeter`
  that the harness drains into the episode record.
- :class:`~cosplay_agents.llm.openai_backend.OpenAIBackend`: any OpenAI-compatible server.
- :class:`~cosplay_agents.llm.local_backend.LocalBackend`: transformers + PEFT adapters
  (imported lazily; needs the ``local`` extra).
- :class:`~cosplay_agents.llm.fake_server.FakeChatServer`: a scripted stdlib server for tests.
- :func:`make_backend`: ``"smollm2"``, ``"local:PATH"``, ``"openai:MODEL"``, ``"fake"``.

Importing this package never imports torch or httpx; the backends do, when built.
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
    Usage,
    UsageMeter,
)
from cosplay_agents.core.replies import match_choice
from cosplay_agents.llm.factory import SPEC_FORMS, make_backend
from cosplay_agents.llm.fake_server import FakeChatServer
from cosplay_agents.llm.local_backend import LocalBackend
from cosplay_agents.llm.openai_backend import OpenAIBackend

if TYPE_CHECKING:
    from cosplay_agents.llm.local_backend import LocalBackend
    from cosplay_agents.llm.openai_backend import OpenAIBackend

__all__ = [
    "SPEC_FORMS",
    "AuthenticationError",
    "BackendError",
    "BackendTimeout",
    "ChatBackend",
    "ChatResult",
    "FakeChatServer",
    "LocalBackend",
    "Message",
    "ModelNotFoundError",
    "OpenAIBackend",
    "Usage",
    "UsageMeter",
    "make_backend",
    "match_choice",
]


def __getattr__(name: str) -> Any:
    """Import the two heavy backends only when first named (httpx, torch stay unloaded)."""
    if name == "OpenAIBackend":
        return OpenAIBackend
    if name == "LocalBackend":
        return LocalBackend
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
