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


# A stop whose SystemExit Python drops (it arrived while a destructor ran, where exceptions are only printed)
# must still keep the process from committing a file and from exiting 0: the CLI test of a stopped generation
# once saw exit 0 and a finished file under load, exactly this.
_DROPPED_STOP = """
import os, signal, sys
from pathlib import Path
from imubench.cli import main
from imubench.io import atomic_write_text, install_stop_handler

class Finalizer:
    def __del__(self):
        os.kill(os.getpid(), signal.SIGTERM)
        sum(range(1000))  # the handler runs here; its SystemExit is printed and dropped

install_stop_handler()
Finalizer()
print("went on", flush=True)
target = Path(sys.argv[1])
if sys.argv[2] == "write":
    atomic_write_text(target, "finished")
else:
    sys.argv = ["imubench", "--help"]
    main()
"""


@pytest.mark.parametrize("what", ["write", "cli"])
def test_a_dropped_stop_request_still_stops(tmp_path: Path, what: str) -> None:
    import subprocess
    import sys

    target = tmp_path / "out.txt"
    proc = subprocess.run([sys.executable, "-c", _DROPPED_STOP, str(target), what], capture_output=True, text=True)
    assert "went on" in proc.stdout, proc.stderr  # the first exception really was dropped
    assert proc.returncode == 143, (proc.returncode, proc.stderr[-500:])
    assert not target.exists() and not list(tmp_path.glob("*.tmp"))
