"""The estimator registry: decorator and lazy registration, conflicts, suggestions, parameters."""

from __future__ import annotations

import numpy as np
import pytest

from imubench import estimators as est
from imubench.estimators import BaseEstimator, TrialSpec, make_estimator, register_estimator


class Const(BaseEstimator):
    """Always the identity orientation."""

    def __init__(self, gain: float = 1.0, label: str = "x"):
        self.gain = gain
        self.label = label

    def step(self, acc, gyr, mag, dt):
        return np.tile([1.0, 0.0, 0.0, 0.0], (acc.shape[0], 1))


@pytest.fixture(autouse=True)
def _clean():
    yield
    for name in ("t-const", "t-lazy", "t-const2"):
        est.unregister_estimator(name)


def test_decorator_registration_and_make() -> None:
    register_estimator("t-const", version="2", family="user", reference="nobody")(Const)
    e = make_estimator("t-const", gain=3.0)
    assert isinstance(e, Const) and e.get_params() == {"gain": 3.0, "label": "x"}
    info = est.estimator_info("t-const")
    assert info.version == "2" and info.description == "Always the identity orientation."
    assert info.default_params() == {"gain": 1.0, "label": "x"}


def test_lazy_string_registration() -> None:
    register_estimator("t-lazy", f"{__name__}:Const", params={"gain": 0.5})
    assert make_estimator("t-lazy").gain == 0.5


def test_conflicting_registration_is_an_error_but_same_target_is_not() -> None:
    register_estimator("t-const", Const)
    register_estimator("t-const", Const)  # re-import of the same module: fine
    with pytest.raises(ValueError, match="already registered"):
        register_estimator("t-const", BaseEstimator)
    register_estimator("t-const", BaseEstimator, overwrite=True)


def test_unknown_name_suggests_close_matches() -> None:
    register_estimator("t-const", Const)
    with pytest.raises(KeyError, match=r"unknown estimator 't-cnst'.*Did you mean 't-const'"):
        make_estimator("t-cnst")


def test_unknown_parameter_lists_accepted_ones() -> None:
    register_estimator("t-const", Const)
    with pytest.raises(TypeError, match=r"no parameter\(s\) \['beta'\].*\['gain', 'label'\]"):
        make_estimator("t-const", beta=1)


def test_bad_family_and_name() -> None:
    with pytest.raises(ValueError, match="family must be one of"):
        register_estimator("t-const", Const, family="magic")
    with pytest.raises(ValueError, match="without spaces"):
        register_estimator("has space", Const)


def test_run_trial_streaming_and_shape_check() -> None:
    spec = TrialSpec(segments=("a", "b"), fs=60.0)
    z = np.zeros((5, 2, 3))
    out = est.run_trial(Const(), z, z, z, 1 / 60, spec)
    assert out.shape == (5, 2, 4) and np.all(out[..., 0] == 1)
    with pytest.raises(ValueError, match=r"returned shape \(2, 4\) at sample 0, expected \(3, 4\)"):
        est.run_trial(Const(), z, z, z, 1 / 60, TrialSpec(segments=("a", "b", "c"), fs=60.0))


def test_builtin_baselines_come_through_the_entry_point() -> None:
    names = {i.name for i in est.list_estimators()}
    if "madgwick-marg" not in names:
        pytest.skip("classical baselines not registered yet")
    assert est.estimator_info("madgwick-marg").family == "classical"
