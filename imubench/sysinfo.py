"""The environment block of result files: library versions, hardware, and the suite's git commit.

Everything here is best effort and never raises: an unknown value is recorded as ``None``.
Git is queried read-only (``--no-optional-locks``, so it never takes the index lock of a checkout).
"""

from __future__ import annotations

import functools
import os
import platform
import shutil
import subprocess
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

from imubench._version import __version__


def available_cores() -> int:
    """CPU cores this process may run on (its affinity mask where the OS has one), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _dist_version(name: str) -> str | None:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def _cpu_model() -> str:
    # /proc/cpuinfo names the model on Linux; platform.processor() is often empty there.
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _gpu() -> str | None:
    # Only ask torch if it is already imported: importing it costs seconds and results do not need it.
    torch = sys.modules.get("torch")
    if torch is not None:
        try:
            if torch.cuda.is_available():
                return ", ".join(torch.cuda.get_device_name(i) for i in range(torch.cuda.device_count()))
        except Exception:  # noqa: BLE001 - a broken CUDA install must not break a result file
            return None
    smi = shutil.which("nvidia-smi")
    if smi:
        try:
            out = subprocess.run([smi, "--query-gpu=name", "--format=csv,noheader"], capture_output=True,
                                 text=True, timeout=5, check=False)  # fmt: skip
            names = [n.strip() for n in out.stdout.splitlines() if n.strip()]
            return ", ".join(names) or None
        except (OSError, subprocess.SubprocessError):
            return None
    return None


def _git(args: list[str], cwd: Path) -> str | None:
    git = shutil.which("git")
    if git is None:
        return None
    try:
        out = subprocess.run([git, "--no-optional-locks", *args], cwd=cwd, capture_output=True, text=True,
                             timeout=10, check=False)  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout if out.returncode == 0 else None


def source_root() -> Path:
    """The directory above the installed ``imubench`` package (the repository root in a checkout)."""
    return Path(__file__).resolve().parents[1]


@functools.lru_cache(maxsize=1)
def git_info() -> dict[str, Any]:
    """``{"git_commit": sha or None, "git_dirty": bool or None}`` of the checkout the suite runs from."""
    root = source_root()
    if not (root / ".git").exists():
        return {"git_commit": None, "git_dirty": None}
    commit = _git(["rev-parse", "HEAD"], root)
    status = _git(["status", "--porcelain", "--untracked-files=no"], root)
    return {
        "git_commit": commit.strip() if commit else None,
        "git_dirty": None if status is None else bool(status.strip()),
    }


@functools.lru_cache(maxsize=1)
def _static_environment() -> dict[str, Any]:
    return {
        "python": platform.python_version(),
        "implementation": platform.python_implementation(),
        "platform": platform.platform(),
        "numpy": _dist_version("numpy"),
        "numba": _dist_version("numba"),
        "torch": _dist_version("torch"),
        "h5py": _dist_version("h5py"),
        "imubench": __version__,
        "cpu": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "gpu": _gpu(),
    }


def environment() -> dict[str, Any]:
    """The result file's ``environment`` block: python/numpy/torch versions, cpu, gpu, git commit and dirty flag."""
    return {**_static_environment(), **git_info()}
