"""The run explorer: a static web page to read runs, episodes and skill banks; run comparison.

``cosplay explore RUN_DIR`` writes the site (:func:`build_site`), ``cosplay compare RUN_A
RUN_B`` prints paired differences (:func:`compare_runs`). This package is a layer above the
harness: it reads run folders through the harness, skills and core modules, and only the CLI
imports it. See ``docs/explorer.md``.
"""

from __future__ import annotations

from cosplay_agents.explorer.compare import Comparison, compare_runs
from cosplay_agents.explorer.compare_text import render_comparison
from cosplay_agents.explorer.runs import Run, load_run
from cosplay_agents.explorer.site import SiteError, SiteResult, build_site

__all__ = [
    "Comparison",
    "Run",
    "SiteError",
    "SiteResult",
    "build_site",
    "compare_runs",
    "load_run",
    "render_comparison",
]
