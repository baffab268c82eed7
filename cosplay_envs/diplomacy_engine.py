"""Deprecated alias of ``cosplay_envs.games.diplomacy_engine``; removed in the next release.

The engine-facing rules moved to ``cosplay_envs.games`` beside the other rules modules;
``load_engine`` is in ``cosplay_envs.diplomacy_v0`` and ``OrderEnforcing`` in
``cosplay_envs.wrappers``. Importing this module still works and warns once.
"""

import warnings

from cosplay_envs.games.diplomacy_engine import *  # noqa: F403

warnings.warn(
    "cosplay_envs.diplomacy_engine is deprecated; import from cosplay_envs.games.diplomacy_engine "
    "(load_engine: cosplay_envs.diplomacy_v0)",
    DeprecationWarning,
    stacklevel=2,
)
