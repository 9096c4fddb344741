"""Shared test configuration.

Every test session gets its own data home (``IMUBENCH_HOME``) in a temporary directory, so nothing is
written to the user's real data directory and small synthetic datasets are generated once per session.
Every test gets its own local leaderboard folder (``IMUBENCH_LEADERBOARD``) and no reference board
(``IMUBENCH_REFERENCE_LEADERBOARD`` empty), so the committed one is never read or touched.
Tests that need an isolated home monkeypatch ``IMUBENCH_HOME`` themselves.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]


def shared_root() -> Path:
    """Location of the read-only reference material (``$IMUBENCH_SHARED`` or ``../shared``)."""
    return Path(os.environ.get("IMUBENCH_SHARED", REPO_ROOT.parent / "shared"))


@pytest.fixture(scope="session", autouse=True)
def _session_data_home(tmp_path_factory: pytest.TempPathFactory) -> Path:
    home = tmp_path_factory.mktemp("imubench-home")
    old = os.environ.get("IMUBENCH_HOME")
    os.environ["IMUBENCH_HOME"] = str(home)
    yield home
    if old is None:
        os.environ.pop("IMUBENCH_HOME", None)
    else:
        os.environ["IMUBENCH_HOME"] = old


@pytest.fixture(autouse=True)
def _isolated_leaderboard(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Each test writes leaderboard entries into its own folder, never into the checkout."""
    path = tmp_path_factory.mktemp("leaderboard")
    monkeypatch.setenv("IMUBENCH_LEADERBOARD", str(path))
    # No reference board unless a test sets one: the committed entries would otherwise join every table.
    monkeypatch.setenv("IMUBENCH_REFERENCE_LEADERBOARD", "")
    return path


@pytest.fixture()
def isolated_home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A fresh, empty data home for one test."""
    home = tmp_path / "home"
    monkeypatch.setenv("IMUBENCH_HOME", str(home))
    return home


@pytest.fixture(scope="session")
def broad_dir() -> Path:
    """The ten real BROAD trials shipped in ../shared/data/broad (skips when absent)."""
    path = shared_root() / "data" / "broad"
    if not path.is_dir():
        pytest.skip(f"real BROAD trials not found at {path} (set IMUBENCH_SHARED to the shared folder)")
    return path
