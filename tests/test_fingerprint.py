"""The code hash of an estimator: it covers the estimator's whole package (an edit of a helper module counts),
is stable while nothing changes, and keys the jobs but not the result file names."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from imubench.estimators.fingerprint import code_sha256
from imubench.estimators.recipe import resolve_estimator

PACKAGE = {
    "__init__.py": "from .filter import Tilt\n",
    "filter.py": textwrap.dedent("""
        import numpy as np
        from .helper import GAIN

        class Tilt:
            def __init__(self, gain: float = GAIN):
                self.gain = gain
            def reset(self, spec):
                self.n = len(spec.segments)
            def step(self, acc, gyr, mag, dt):
                return np.tile([1.0, 0.0, 0.0, 0.0], (self.n, 1))
        """),
    "helper.py": "GAIN = 1.0\n",
}
SCRIPT = ("import sys, json; from imubench.estimators.recipe import resolve_estimator; "
          "s = resolve_estimator(sys.argv[1]); print(json.dumps([s.key, s.job_key, s.code_sha256]))")  # fmt: skip


def _keys(root: Path, spec: str) -> list[str]:
    env = {"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin"}
    out = subprocess.run([sys.executable, "-c", SCRIPT, spec], capture_output=True, text=True, env=env, check=True)
    return __import__("json").loads(out.stdout)


@pytest.fixture()
def package(tmp_path: Path) -> Path:
    pkg = tmp_path / "tiltpkg"
    pkg.mkdir()
    for name, text in PACKAGE.items():
        (pkg / name).write_text(text)
    return tmp_path


def test_an_edit_of_a_helper_module_changes_the_job_key_but_not_the_result_key(package: Path) -> None:
    key, job_key, code = _keys(package, "tiltpkg:Tilt")
    cache = package / "tiltpkg" / "__pycache__"
    cache.mkdir(exist_ok=True)
    (cache / "stray.cpython-311.pyc").write_bytes(b"\0" * 16)
    assert _keys(package, "tiltpkg:Tilt") == [key, job_key, code]  # byte-code caches do not count
    (package / "tiltpkg" / "helper.py").write_text("GAIN = 1.0  # the same value, other code\n")
    key2, job_key2, code2 = _keys(package, "tiltpkg:Tilt")
    assert code2 != code and job_key2 != job_key
    assert key2 == key  # result files keep their names: a rerun replaces its results


def test_registered_baselines_and_instances_carry_the_code_hash() -> None:
    import baselines  # noqa: F401  (registers the estimators)

    spec = resolve_estimator("madgwick-marg")
    assert spec.code_sha256 is not None and len(spec.code_sha256) == 64
    assert spec.job_key != spec.key
    # The same class from the same package is one code hash, whichever way it is named.
    assert code_sha256(spec.factory) == spec.code_sha256 == resolve_estimator(spec.build()).code_sha256
