"""Training curves and bank growth of a co-evolution run (matplotlib, Agg backend)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["plot_run"]


def plot_run(metrics: Sequence[dict[str, Any]], out_dir: str | Path) -> list[Path]:
    """Write ``curves.png`` (train / validation return per iteration) and ``bank_growth.png``."""
    import matplotlib  # slow to import; only plotting pays for it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # slow to import; only plotting pays for it

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    its = [m["iteration"] for m in metrics]
    paths = []
    fig, ax = plt.subplots(figsize=(6, 3.5))
    train = [(m["iteration"], m["train_env_return"]) for m in metrics if "train_env_return" in m]
    if train:
        ax.plot(*zip(*train, strict=True), marker="o", label="train (env return)")
    ax.plot(its, [m["validation_return"] for m in metrics], marker="s", label="validation")
    ax.set_xlabel("co-evolution iteration")
    ax.set_ylabel("mean episode return")
    ax.legend()
    fig.tight_layout()
    paths.append(out / "curves.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.step(its, [m.get("bank_skills", 0) for m in metrics], where="post", marker="o")
    ax.set_xlabel("co-evolution iteration")
    ax.set_ylabel("active skills in the bank")
    fig.tight_layout()
    paths.append(out / "bank_growth.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    return paths
