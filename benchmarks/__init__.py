"""Speed and learning benchmarks, run from the repository root; not part of the wheel.

Each speed benchmark is one script (``python benchmarks/scaling.py``); the learning benchmark
is a package, ``python -m benchmarks.learning``. This file makes ``benchmarks`` a regular
package, so that ``-m`` takes this folder even where an installed distribution also has a
top-level ``benchmarks`` (a namespace folder would lose to it).
"""
