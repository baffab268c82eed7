"""Deprecated alias of ``cosplay_agents.llm.protocol``, which moved to ``cosplay_agents.core``.

Removed in the next release; importing it still works and warns once.
"""

import warnings

from cosplay_agents.core.chat import *  # noqa: F403
from cosplay_agents.core.loops import *  # noqa: F403
from cosplay_agents.core.replies import *  # noqa: F403

warnings.warn(
    "cosplay_agents.llm.protocol is deprecated; import from "
    "cosplay_agents.core.chat / cosplay_agents.core.replies / cosplay_agents.core.loops instead",
    DeprecationWarning,
    stacklevel=2,
)
