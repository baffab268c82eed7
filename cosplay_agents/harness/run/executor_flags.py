"""``cosplay bench`` flags that choose where episodes run: ``--executor``, ``--ray-*``.

Kept apart from :mod:`cosplay_agents.harness.run.ray_executor` so the command line can offer the
flags (and say what is missing) without Ray installed: Ray is imported only when
``--executor ray`` builds a :class:`~cosplay_agents.harness.run.ray_executor.RayExecutor`.
"""

from __future__ import annotations

import argparse

from cosplay_agents.harness.run.ray_executor import RayExecutor, RayExecutorError

__all__ = ["RayExecutorError", "add_executor_arguments", "executor_from_args"]


def add_executor_arguments(parser: argparse.ArgumentParser) -> None:
    """``--executor local|ray``, ``--ray-address`` and ``--ray-workers`` (``cosplay bench``)."""
    group = parser.add_argument_group("executor", "where episodes run")
    group.add_argument(
        "--executor",
        choices=("local", "ray"),
        default="local",
        help="local: asyncio tasks in this process (default); ray: Ray actors on a cluster "
        "(pip install 'cosplay[ray]')",
    )
    group.add_argument(
        "--ray-address",
        metavar="ADDRESS",
        help="the Ray cluster: auto (started with `ray start` here), HOST:PORT or "
        "ray://HOST:10001; default RAY_ADDRESS, else a local Ray for this run",
    )
    group.add_argument(
        "--ray-workers",
        type=_positive_int,
        metavar="N",
        help="worker actors, one CPU each (default: one per CPU of the cluster)",
    )


def executor_from_args(args: argparse.Namespace) -> str | RayExecutor:
    """The executor the flags of :func:`add_executor_arguments` select.

    Raises:
        RayExecutorError: a ``--ray-*`` flag without ``--executor ray``, or Ray not installed
            (the message says what to install).
    """
    if args.executor != "ray":
        given = [f for f, v in (("--ray-address", args.ray_address),
                                ("--ray-workers", args.ray_workers)) if v is not None]  # fmt: skip
        if given:
            raise RayExecutorError(f"{' and '.join(given)} need --executor ray")
        return "local"
    try:
        return RayExecutor(address=args.ray_address, workers=args.ray_workers)
    except ImportError as exc:
        raise RayExecutorError(str(exc)) from exc


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value
