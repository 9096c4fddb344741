"""Atomic writes and the data home."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from imubench import paths
from imubench.io import atomic_path, atomic_write_json


def test_data_home_follows_the_environment(isolated_home: Path) -> None:
    assert paths.data_home() == isolated_home
    assert paths.datasets_dir() == isolated_home / "datasets" and paths.datasets_dir().is_dir()


def test_atomic_write_keeps_the_old_file_on_error(tmp_path: Path) -> None:
    target = tmp_path / "x.json"
    atomic_write_json(target, {"a": 1})
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("partial")
        raise RuntimeError("boom")
    assert json.loads(target.read_text()) == {"a": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["x.json"]


def test_json_is_stable_and_rejects_nan(tmp_path: Path) -> None:
    atomic_write_json(tmp_path / "a.json", {"b": 1, "a": [1, 2]})
    assert (tmp_path / "a.json").read_text() == '{\n  "a": [\n    1,\n    2\n  ],\n  "b": 1\n}\n'
    with pytest.raises(ValueError):
        atomic_write_json(tmp_path / "n.json", {"x": float("nan")})
    assert not (tmp_path / "n.json").exists()
