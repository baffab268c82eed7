"""A wheel of the project installed into a fresh venv, as another project would install it.

Built once per session from a copy of the source (so the shared checkout gets no ``build/``
folder), installed with ``--no-deps`` into a venv of its own; the runtime dependencies come
from the project venv's site-packages through a ``.pth`` path line, which keeps the test
offline and fast. A path line does not run the project venv's editable-install hook, so the
only ``cosplay_agents`` the fresh venv can import is the wheel's.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import venv
from collections.abc import Callable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
#: What a source distribution holds; everything else (tests, docs, runs) stays out.
_SOURCES = ("pyproject.toml", "README.md", "LICENSE", "cosplay_envs", "cosplay_agents")


@pytest.fixture(scope="session")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The project's wheel, built without build isolation (no registry is needed)."""
    src = tmp_path_factory.mktemp("src")
    for name in _SOURCES:
        path = ROOT / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(path, src / name)
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
         "--disable-pip-version-check", "-w", str(out), str(src)],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    (built,) = out.glob("cosplay-*.whl")
    return built


@pytest.fixture(scope="session")
def installed(wheel: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The ``bin`` folder of a fresh venv holding only the wheel (plus the runtime deps)."""
    root = tmp_path_factory.mktemp("venv")
    venv.create(root, with_pip=False)
    bin_dir = root / ("Scripts" if os.name == "nt" else "bin")
    python = bin_dir / "python"
    purelib = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
        check=True, capture_output=True, text=True,
    ).stdout.strip()  # fmt: skip
    Path(purelib, "_project_deps.pth").write_text(sysconfig.get_path("purelib") + "\n")
    subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(python), "install", "-q", "--no-deps",
         "--disable-pip-version-check", str(wheel)],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    return bin_dir


Runner = Callable[[list[str]], subprocess.CompletedProcess[str]]


@pytest.fixture
def run_installed(installed: Path, tmp_path: Path) -> Runner:
    """Run a command of the fresh venv from a folder outside the checkout.

    The venv's ``bin`` comes first on ``PATH`` (so ``cosplay`` and ``python`` are its own) and
    ``PYTHONPATH`` is dropped, so nothing of the checkout can be imported by accident.
    """
    env = {k: v for k, v in os.environ.items() if k not in {"PYTHONPATH", "VIRTUAL_ENV"}}
    env["PATH"] = f"{installed}{os.pathsep}{env.get('PATH', '')}"
    env.setdefault("MPLBACKEND", "Agg")

    def run(args: list[str]) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            args, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120
        )

    return run
