"""Deprecated alias of ``cosplay_agents.trajectory``, which moved to ``cosplay_agents.core``.

Removed in the next release; importing it still works and warns once.
"""

import warnings

from cosplay_agents.core.trajectory import *  # noqa: F403

warnings.warn(
    "cosplay_agents.trajectory is deprecated; import from cosplay_agents.core.trajectory instead",
    DeprecationWarning,
    stacklevel=2,
)
