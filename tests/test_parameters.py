"""Parameters are read by their declared types (CLI text, Python values, gym.make options), never as truthy text."""

from __future__ import annotations

import inspect
from pathlib import Path

import numpy as np
import pytest
from test_results import make_toy_dataset

import imubench
from imubench.envs.trial_env import TrialEnv
from imubench.errors import ParameterError
from imubench.estimators.parameters import coerce_parameters, parse_bool
from imubench.estimators.recipe import resolve_estimator


@pytest.mark.parametrize("text", ["False", "false", "no", "OFF", "0", False, 0])
def test_false_in_any_spelling_is_false(text: object) -> None:
    est = imubench.make_estimator("madgwick-marg", broad_compat=text)
    assert est.broad_compat is False


@pytest.mark.parametrize("text", ["True", "yes", "on", "1", True])
def test_true_in_any_spelling_is_true(text: object) -> None:
    assert imubench.make_estimator("madgwick-marg", broad_compat=text).broad_compat is True


def test_text_that_is_not_a_boolean_is_refused_naming_the_parameter() -> None:
    with pytest.raises(ParameterError, match=r"parameter 'broad_compat' of estimator 'madgwick-marg' expects true or "
                                             r"false .* got 'maybe'"):  # fmt: skip
        imubench.make_estimator("madgwick-marg", broad_compat="maybe")
    with pytest.raises(ParameterError, match="expects true or false"):
        imubench.make_estimator("madgwick-marg", broad_compat=2)


def test_numbers_are_parsed_and_non_numbers_refused() -> None:
    est = imubench.make_estimator("madgwick-marg", beta="0.25")
    assert est.beta == 0.25 and isinstance(est.beta, float)
    with pytest.raises(ParameterError, match=r"parameter 'beta' .* expects a number, got 'fast'"):
        imubench.make_estimator("madgwick-marg", beta="fast")
    with pytest.raises(ParameterError, match="expects a number, got the boolean True"):
        imubench.make_estimator("madgwick-marg", beta=True)


def test_learned_hyperparameters_are_typed() -> None:
    est = imubench.make_estimator("lstm", hidden="16", layers="1")
    assert est.hyperparameters()["hidden"] == 16 and est.hyperparameters()["layers"] == 1
    with pytest.raises(ParameterError, match=r"parameter 'hidden' .* expects an integer, got 'abc'"):
        imubench.make_estimator("lstm", hidden="abc")
    gate = imubench.make_estimator("comp-lstm", gate="False").hyperparameters()["gate"]
    assert gate is False


def test_the_recorded_parameters_are_the_typed_ones() -> None:
    spec = resolve_estimator("madgwick-marg", {"broad_compat": "False", "beta": "0.2"})
    assert spec.params["broad_compat"] is False and spec.params["beta"] == 0.2
    assert spec.key == resolve_estimator("madgwick-marg", {"broad_compat": False, "beta": 0.2}).key


def test_untyped_parameters_keep_the_json_reading() -> None:
    def factory(a=None, b: tuple = (), c: str = "x", d: float | None = None):  # noqa: ANN001, ANN202
        return None

    params = inspect.signature(factory).parameters.values()
    out = coerce_parameters("estimator 'f'", factory, params, {"a": "[1, 2]", "b": "[3]", "c": "007", "d": "none"})
    assert out == {"a": (1, 2), "b": (3,), "c": "007", "d": None}


def test_environment_options_are_typed(tmp_path: Path) -> None:
    toy = make_toy_dataset(tmp_path / "toy.h5", n_test=1)
    env = TrialEnv(toy, use_magnetometer="no")
    assert env.use_magnetometer is False
    obs, _ = env.reset(seed=0)
    assert not obs["mag"].any()  # the magnetometer really is off
    with pytest.raises(ParameterError, match="option 'use_magnetometer' of the environment expects true or false"):
        TrialEnv(toy, use_magnetometer="nope")
    assert parse_bool("off", "x") is False


def test_a_complex_action_is_refused_not_truncated(tmp_path: Path) -> None:
    from imubench.envs.trial_env import InvalidActionError

    toy = make_toy_dataset(tmp_path / "toy.h5", n_test=1)
    env = TrialEnv(toy)
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, dtype=complex)
    action[:, 0] = 1 + 1j
    with pytest.raises(InvalidActionError, match="must be real quaternions"):
        env.step(action)


def test_an_estimate_that_mutates_its_inputs_is_not_refused_by_the_stream_check(tmp_path: Path) -> None:
    from test_results import ToyTilt

    from imubench.harness import evaluate

    class Scribbler(ToyTilt):
        def estimate(self, acc, gyr, mag, dt):  # type: ignore[no-untyped-def]  # noqa: ANN001, ANN201
            out = super().estimate(acc, gyr, mag, dt)
            acc[...] = 0.0  # a correct fast path that scribbles on its inputs afterwards
            return out

    toy = make_toy_dataset(tmp_path / "toy.h5", n_test=1)
    plain = evaluate(ToyTilt(), toy, progress=False, out_dir=tmp_path / "a")
    scribbled = evaluate(Scribbler(), toy, progress=False, out_dir=tmp_path / "b")
    assert scribbled.summary["qad_mean_deg"] == plain.summary["qad_mean_deg"]


def test_reproduce_table_cells_keep_a_status_short() -> None:
    from imubench.studies.reproduce_nn import STATUS_CELL_CHARS, short_status

    long = "no shipped weights for synth-ergowear: " + "x" * 200 + "; details"
    assert len(short_status(long)) <= STATUS_CELL_CHARS and short_status(long).endswith("…")
    assert short_status("not registered") == "not registered" and short_status("") == ""
