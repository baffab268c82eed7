"""Deprecated alias of ``cosplay_agents.policy``, which moved to ``cosplay_agents.core``.

Removed in the next release; importing it still works and warns once.
"""

import warnings

from cosplay_agents.core.policy import *  # noqa: F403

warnings.warn(
    "cosplay_agents.policy is deprecated; import from cosplay_agents.core.policy instead",
    DeprecationWarning,
    stacklevel=2,
)
