"""An estimator named by its code: ``path/to/file.py:Class`` and ``module:Class`` (gymnasium's entry-point
convention) wherever a name is accepted, typed ``-p`` parameters, the code recorded in the result, workers that
rebuild it, and one-line errors for a spec that does not name an estimator."""

from __future__ import annotations

import hashlib
import json
import pickle
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from imubench import estimators as est
from imubench.cli import app
from imubench.errors import ImubenchError
from imubench.estimators.recipe import resolve_estimator

runner = CliRunner()

REPO = Path(__file__).resolve().parents[1]

FILTER = """
import numpy as np
from imubench.estimators import BaseEstimator


class {cls}(BaseEstimator):
    \"\"\"Identity orientation for every segment.\"\"\"

    version = "1.2"

    def __init__(self, gain: float = 1.0, flip: bool = False):
        self.gain = gain
        self.flip = flip

    def step(self, acc, gyr, mag, dt):
        return np.tile([1.0, 0.0, 0.0, 0.0], (acc.shape[0], 1))


class NotAnEstimator:
    pass


def make_list():
    return []
"""


@pytest.fixture()
def user_file(tmp_path: Path, request: pytest.FixtureRequest):
    """A user's file with an estimator class named after the test (registered names are per process)."""
    cls = "Spec" + "".join(p.capitalize() for p in request.node.name.split("[")[0].split("_")[1:4])
    path = tmp_path / "my_filter.py"
    path.write_text(FILTER.format(cls=cls))
    yield path, cls
    est.unregister_estimator(cls)


def _run(*args: str) -> tuple[int, str]:
    res = runner.invoke(app, list(args))
    return res.exit_code, res.output


def test_cli_evaluates_a_file_spec_with_typed_params_in_workers_and_records_the_code(user_file) -> None:
    path, cls = user_file
    code, out = _run("evaluate", f"{path}:{cls}", "-d", "synth-mtwawinda", "--scale", "small", "-p", "gain=2",
                     "-p", "flip=no", "-j", "2", "--format", "json")  # fmt: skip
    assert code == 0, out
    d = json.loads(out)
    e = d["estimator"]
    assert e["name"] == cls and e["version"] == "1.2" and e["family"] == "user"
    assert e["params"] == {"gain": 2.0, "flip": False}  # typed by the constructor, as for registered names
    assert e["source"]["kind"] == "file" and e["source"]["path"] == str(path.resolve())
    assert e["source"]["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    assert e["source"]["spec"] == f"{path}:{cls}" and e["target"] == f"{path}:{cls}"
    assert d["timing"]["n_jobs"] == d["split"]["n_trials"] > 1  # jobs ran (in two worker processes)


def test_a_module_spec_resolves_and_records_the_module_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "userfilters_mod.py").write_text(FILTER.format(cls="SpecModuleFilter"))
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        spec = resolve_estimator("userfilters_mod:SpecModuleFilter", {"gain": "3"})
        assert spec.name == "SpecModuleFilter" and spec.params["gain"] == 3.0
        assert spec.source is not None and spec.source["kind"] == "module"
        assert spec.source["path"] == str((tmp_path / "userfilters_mod.py").resolve())
        assert spec.record()["source"]["module"] == "userfilters_mod"
    finally:
        est.unregister_estimator("SpecModuleFilter")
        sys.modules.pop("userfilters_mod", None)


def test_a_class_the_file_registers_keeps_its_registered_name_and_version() -> None:
    spec = resolve_estimator(f"{REPO / 'examples' / 'my_estimator.py'}:GyroTriad")
    assert (spec.name, spec.version, spec.family) == ("example-gyro-triad", "0.1", "user")
    assert spec.source is not None and spec.source["path"].endswith("examples/my_estimator.py")
    # The registered name now resolves to the same code, with its source, in this process.
    assert est.estimator_info("example-gyro-triad").source == spec.source


def test_a_pickled_spec_is_rebuilt_from_its_file_in_a_fresh_process_and_an_edit_is_refused(
    user_file, tmp_path: Path
) -> None:
    path, cls = user_file
    blob = tmp_path / "spec.pkl"
    blob.write_bytes(pickle.dumps(resolve_estimator(f"{path}:{cls}", {"gain": "0.5"})))
    script = (f"import pickle; s = pickle.load(open({str(blob)!r}, 'rb')); e = s.build(); "
              "print(type(e).__name__, e.gain, s.key[:8])")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True).stdout.split()
    assert out[:2] == [cls, "0.5"]
    path.write_text(path.read_text() + "\n# edited\n")
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert res.returncode != 0 and "changed while it was in use" in res.stderr


def test_editing_the_file_changes_the_cache_key(user_file) -> None:
    path, cls = user_file
    before = resolve_estimator(f"{path}:{cls}").key
    path.write_text(path.read_text().replace("1.0, 0.0, 0.0, 0.0", "0.0, 1.0, 0.0, 0.0"))
    after = resolve_estimator(f"{path}:{cls}")
    assert after.key != before  # a cached job of the old code is never reused
    assert after.build().step(*[__import__("numpy").zeros((2, 3))] * 3, 0.01)[0, 1] == 1.0


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("{dir}/absent.py:X", r"absent.py does not exist; expected 'module:Class' or 'path/to/file.py:Class'"),
        ("{path}:{cls}x", r"no class or factory '{cls}x' in file .*my_filter.py\. Did you mean '{cls}'\?"),
        ("{path}:NotAnEstimator", r"class NotAnEstimator is not an estimator: it has no reset\(\) or step\(\)"),
        ("{path}:make_list", r"returned list, which is not an estimator"),
        ("{dir}/broken.py:X", r"running .*broken.py failed: line 3: NameError: name 'undefined_name' is not defined"),
        ("{path}:1bad", r"expected 'module:Class' or 'path/to/file.py:Class' \(a Python name after the last ':'\)"),
        ("no_such_module_xyz:X", r"no module named 'no_such_module_xyz' on the Python path"),
        ("{dir}/notes.txt:X", r"notes.txt is not a Python file \(.py\)"),
    ],
)
def test_a_spec_that_names_no_estimator_is_one_clear_line(user_file, tmp_path: Path, spec: str, message: str) -> None:
    path, cls = user_file
    (tmp_path / "broken.py").write_text("import os\n\nundefined_name()\n")
    (tmp_path / "notes.txt").write_text("x")
    text = spec.format(dir=tmp_path, path=path, cls=cls)
    with pytest.raises(ImubenchError, match=message.format(cls=cls)) as info:
        est.make_estimator(text)
    assert "\n" not in str(info.value)


def test_the_cli_prints_a_bad_spec_as_one_line(user_file, tmp_path: Path) -> None:
    path, cls = user_file
    for args, message in ((["evaluate", f"{path}:{cls}x", "-d", "synth-mtwawinda"], f"Did you mean '{cls}'?"),
                          (["check", "./absent.py:X"], "absent.py does not exist")):  # fmt: skip
        proc = subprocess.run([sys.executable, "-c", "from imubench.cli import main; main()", *args],
                              capture_output=True, text=True, cwd=tmp_path)  # fmt: skip
        assert proc.returncode == 2 and proc.stdout == "", proc.stderr
        assert proc.stderr.startswith("error: ") and proc.stderr.count("\n") == 1 and message in proc.stderr


def test_registered_names_still_win_and_unknown_names_point_at_specs() -> None:
    assert est.estimator_info("madgwick-marg").source is None
    with pytest.raises(KeyError, match="'path/to/file.py:Class'"):
        est.estimator_info("madgwik-marg")


def test_run_baselines_and_study_robustness_take_a_file_spec(user_file) -> None:
    path, cls = user_file
    code, out = _run("run-baselines", "-d", "synth-mtwawinda", "--scale", "small", "-e", f"{path}:{cls}",
                     "-e", "integral", "-j", "1", "--format", "json")  # fmt: skip
    assert code == 0, out
    names = {r["estimator"]["name"]: r["estimator"] for r in json.loads(out)["results"]}
    assert set(names) == {cls, "integral"} and names[cls]["source"]["path"] == str(path.resolve())
    # On the board the user's row is not called a baseline, and its reproduce command names the code, not the name
    # (which only a process that loaded the file knows).
    from imubench import leaderboard
    from imubench.site.model import reproduce_command

    entries = {d["estimator"]["name"]: d for d in leaderboard.load_entries()}
    assert (entries[cls]["entry"]["kind"], entries["integral"]["entry"]["kind"]) == ("user", "baseline")
    command = reproduce_command(entries[cls])
    assert command.startswith(f"imubench evaluate {path.resolve()}:{cls} --dataset synth-mtwawinda")
    assert reproduce_command(entries["integral"]).startswith("imubench evaluate integral --dataset")
    code, out = _run("study", "robustness", "-e", f"{path}:{cls}", "-d", "synth-mtwawinda", "--scale", "small",
                     "--kind", "dropout", "--trials", "1", "-j", "1", "--no-cache", "--format", "json",
                     "--out", str(path.parent / "rob"))  # fmt: skip
    assert code == 0, out
    cells = json.loads(out)["cells"]
    assert cells and {c["estimator"] for c in cells} == {cls} and all(c["error"] is None for c in cells)
