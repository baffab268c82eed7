"""Deprecated alias of ``cosplay_agents.atomic``, which moved to ``cosplay_agents.core``.

Removed in the next release; importing it still works and warns once.
"""

import warnings

from cosplay_agents.core.atomic import *  # noqa: F403

warnings.warn(
    "cosplay_agents.atomic is deprecated; import from cosplay_agents.core.atomic instead",
    DeprecationWarning,
    stacklevel=2,
)
