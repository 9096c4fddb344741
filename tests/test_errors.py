"""One error hierarchy: user errors derive from ImubenchError (and the builtin a caller would catch), share one
"did you mean" helper, and the CLI prints them as one line while any other exception keeps its traceback."""

from __future__ import annotations

import pytest

from imubench import errors
from imubench.data.catalog import info
from imubench.estimators import estimator_info
from imubench.leaderboard import SubmissionError
from imubench.results import PredictionsError, ResultSchemaError


def test_did_you_mean_suggests_only_close_names() -> None:
    assert errors.did_you_mean("madgwik-marg", ["madgwick-marg", "ekf-imu"]) == " Did you mean 'madgwick-marg'?"
    assert errors.did_you_mean("zzzz", ["madgwick-marg", "ekf-imu"]) == ""


def test_unknown_names_are_key_errors_with_a_readable_message() -> None:
    with pytest.raises(errors.UnknownNameError) as e:
        estimator_info("madgwick-mrag")
    assert isinstance(e.value, KeyError) and isinstance(e.value, errors.ImubenchError)
    assert "Did you mean 'madgwick-marg'" in str(e.value)
    assert not str(e.value).startswith('"')  # not KeyError's repr
    with pytest.raises(KeyError, match="Did you mean 'synth-ergowear'"):
        info("synth-ergowaer")


def test_problem_reports_share_one_base_and_list_every_problem() -> None:
    for cls in (PredictionsError, SubmissionError):
        err = cls(["a is wrong", "b is wrong"])
        assert isinstance(err, errors.ProblemsError) and isinstance(err, ValueError)
        assert err.problems == ["a is wrong", "b is wrong"]
        assert "2 problem(s)" in str(err) and "  - b is wrong" in str(err)
    assert issubclass(ResultSchemaError, errors.ProblemsError)


def test_cli_prints_user_errors_as_one_line_and_bugs_as_tracebacks(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import imubench.cli as cli

    def user_error() -> None:
        raise errors.UnknownNameError.of("estimator", "x", ["y"])

    monkeypatch.setattr(cli, "app", user_error)
    with pytest.raises(SystemExit) as ex:
        cli.main()
    assert ex.value.code == 2
    assert capsys.readouterr().err == "error: unknown estimator 'x'.\n"

    def bug() -> None:
        raise KeyError("internal")

    monkeypatch.setattr(cli, "app", bug)
    with pytest.raises(KeyError, match="internal"):  # not swallowed: a bug keeps its traceback
        cli.main()
