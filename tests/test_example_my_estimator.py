"""examples/my_estimator.py runs top to bottom: register, check_estimator, one episode through gymnasium.make."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest
from helpers_env import install_imported, synth_available

import imubench

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "my_estimator.py"


@pytest.fixture(scope="module")
def example() -> ModuleType:
    # One module name for every importer (examples/submit_my_estimator.py uses it too), so the example's
    # registration is made once and never clashes with itself.
    if "my_estimator" in sys.modules:
        return sys.modules["my_estimator"]
    spec = importlib.util.spec_from_file_location("my_estimator", EXAMPLE)
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_the_example_estimator_is_registered_and_conforms(example: ModuleType) -> None:
    info = imubench.estimators.estimator_info("example-gyro-triad")
    assert info.family == "user" and info.load() is example.GyroTriad
    assert imubench.check_estimator("example-gyro-triad").passed


def test_the_example_tracks_a_clean_recording(example: ModuleType, isolated_home: Path, capsys) -> None:
    install_imported("cip-mtwawinda", n_samples=120)
    qad = example.main("imubench:imubench/CIPMTwAwinda-v0")
    out = capsys.readouterr().out
    assert "[ok  ] causality_estimate" in out and "QAD" in out
    # Toy data are nearly noise-free: TRIAD + integration stays within a degree over 2 s.
    assert 0 < qad < 1.0


def run_script(home: Path, *args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "IMUBENCH_HOME": str(home)}
    return subprocess.run([sys.executable, str(EXAMPLE), *args], env=env, capture_output=True, text=True,
                          timeout=300, check=False)  # fmt: skip


def test_the_script_runs_as_a_program(isolated_home: Path) -> None:
    install_imported("cip-mtwawinda", n_samples=60)
    proc = run_script(isolated_home, "imubench/CIPMTwAwinda-v0")
    assert proc.returncode == 0, proc.stderr
    assert "imubench/CIPMTwAwinda-v0 trial subject01_walk_1: QAD" in proc.stdout


def test_the_script_runs_on_the_default_synthetic_env() -> None:
    if not synth_available():
        pytest.skip("the synthetic datasets (imubench.data.synth.generate_dataset) are not available yet")
    from helpers_env import synth_small

    synth_small("synth-mtwawinda")  # generated once per session in the session data home
    proc = run_script(Path(os.environ["IMUBENCH_HOME"]))
    assert proc.returncode == 0, proc.stderr
    assert "imubench:imubench/SynthMTwAwinda-v0 trial" in proc.stdout
