"""``compare`` by name when one estimator has results with several parameter sets: the registered defaults
unless told otherwise, said in the output, and every side's parameters in the header."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from test_results import make_toy_dataset
from typer.testing import CliRunner

from imubench.cli import app
from imubench.errors import InputError
from imubench.harness import evaluate
from imubench.leaderboard.compare import compare, format_comparison

runner = CliRunner()


@pytest.fixture()
def evaluated(isolated_home: Path, tmp_path: Path) -> dict[str, float]:
    """madgwick-marg evaluated with its defaults and, later, with beta=0.3; integral once. Overall QAD each."""
    ds = make_toy_dataset(tmp_path / "toy.h5", n_test=5, name="toy")
    out = {}
    for key, name, params in (("default", "madgwick-marg", None), ("beta03", "madgwick-marg", {"beta": "0.3"}),
                              ("integral", "integral", None)):  # fmt: skip
        out[key] = evaluate(name, ds, params=params, progress=False).summary["qad_mean_deg"]
    assert out["default"] != out["beta03"]
    return out


def test_several_parameter_sets_mean_the_registered_defaults_and_say_so(evaluated: dict[str, float]) -> None:
    c = compare("madgwick-marg", "integral", dataset="toy", n_boot=200)
    assert c.a_params == {"beta": 0.041, "broad_compat": False}  # not the latest result (beta 0.3)
    assert c.rows[0]["a_mean_deg"] == pytest.approx(evaluated["default"], rel=1e-9)
    assert len(c.notes) == 1 and "2 parameter sets found; using the registered defaults" in c.notes[0]
    text = format_comparison(c)
    assert "A = madgwick-marg@" in text and "(beta=0.041, broad_compat=False)" in text
    assert "B = integral@" in text and "(no parameters)" in text
    assert "note: A = madgwick-marg: 2 parameter sets found" in text and "--a-param" in text


def test_a_param_chooses_the_other_set_typed_as_for_evaluate(evaluated: dict[str, float]) -> None:
    c = compare("integral", "madgwick-marg", dataset="toy", n_boot=200, params_b={"beta": "0.3"})
    assert c.b_params["beta"] == 0.3 and c.rows[0]["b_mean_deg"] == pytest.approx(evaluated["beta03"], rel=1e-9)
    assert "the parameter set asked for (beta='0.3')" in c.notes[0]
    with pytest.raises(InputError, match=r"no result of 'madgwick-marg' with beta='0.7'.*\(beta=0.041"):
        compare("integral", "madgwick-marg", dataset="toy", n_boot=200, params_b={"beta": "0.7"})


def test_the_cli_names_the_parameters_and_takes_a_and_b_params(evaluated: dict[str, float]) -> None:
    res = runner.invoke(app, ["compare", "madgwick-marg", "madgwick-marg", "-d", "toy", "--n-boot", "200",
                              "--b-param", "beta=0.3", "--format", "json"])  # fmt: skip
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    assert d["a_params"]["beta"] == 0.041 and d["b_params"]["beta"] == 0.3
    assert d["difference_deg"] == pytest.approx(evaluated["default"] - evaluated["beta03"], rel=1e-9)
    assert any("registered defaults" in n for n in d["notes"]) and any("asked for" in n for n in d["notes"])


def test_one_parameter_set_is_used_as_it_is_without_a_note(isolated_home: Path, tmp_path: Path) -> None:
    ds = make_toy_dataset(tmp_path / "toy.h5", n_test=5, name="toy")
    evaluate("madgwick-marg", ds, params={"beta": "0.3"}, progress=False)
    evaluate("integral", ds, progress=False)
    c = compare("madgwick-marg", "integral", dataset="toy", n_boot=200)
    assert c.a_params["beta"] == 0.3 and c.notes == []
    assert "(beta=0.3, broad_compat=False)" in format_comparison(c)


def test_compare_takes_a_file_spec_and_finds_its_results(isolated_home: Path, tmp_path: Path) -> None:
    from imubench import estimators as est

    (tmp_path / "mine.py").write_text(
        "import numpy as np\nfrom imubench.estimators import BaseEstimator\n\n\nclass CmpMine(BaseEstimator):\n"
        "    def step(self, acc, gyr, mag, dt):\n        return np.tile([1.0, 0, 0, 0], (acc.shape[0], 1))\n"
    )
    try:
        ds = make_toy_dataset(tmp_path / "toy.h5", n_test=5, name="toy")
        mine = evaluate(f"{tmp_path / 'mine.py'}:CmpMine", ds, progress=False)
        evaluate("integral", ds, progress=False)
        c = compare(f"{tmp_path / 'mine.py'}:CmpMine", "integral", dataset="toy", n_boot=200)
        assert c.a == "CmpMine@0" and c.rows[0]["a_mean_deg"] == pytest.approx(mine.summary["qad_mean_deg"])
        with pytest.raises(FileNotFoundError, match="absent.py does not exist"):
            compare(f"{tmp_path / 'absent.py'}:X", "integral", dataset="toy")
    finally:
        est.unregister_estimator("CmpMine")
