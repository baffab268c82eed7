"""Shared test configuration: headless plotting, no network, and the optional-extra markers."""

from __future__ import annotations

import os

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
# Two cores, shared: torch's intra-op threads spin-wait on each other and slow small models
# several-fold, so tests run torch on one thread (set before anything imports torch).
os.environ.setdefault("OMP_NUM_THREADS", "1")
