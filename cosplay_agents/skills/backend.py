"""Deprecated alias: the skill stages' chat helpers and protocol moved; removed next release.

``choose`` / ``ask_json`` are in :mod:`cosplay_agents.skills.llm_hooks`; ``ChatBackend``,
``GroupSampler`` and ``Message`` in :mod:`cosplay_agents.core.chat`; ``parse_json_object`` in
:mod:`cosplay_agents.core.replies`. Importing this module still works and warns once.
"""

import warnings

from cosplay_agents.core.chat import ChatBackend, GroupSampler, Message
from cosplay_agents.core.replies import parse_json_object
from cosplay_agents.skills.llm_hooks import ask_json, choose

__all__ = ["ChatBackend", "GroupSampler", "Message", "ask_json", "choose", "parse_json_object"]

warnings.warn(
    "cosplay_agents.skills.backend is deprecated; import choose/ask_json from "
    "cosplay_agents.skills.llm_hooks and the chat protocol from cosplay_agents.core.chat",
    DeprecationWarning,
    stacklevel=2,
)
