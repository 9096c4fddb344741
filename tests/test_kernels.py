"""The learned rows' numba kernels: the vectorised gate activations and the blocked matrix-vector product."""

from __future__ import annotations

import numpy as np
import pytest

from imubench.training import kernels


def _values() -> np.ndarray:
    rng = np.random.default_rng(7)
    special = [0.0, -0.0, 1e-300, -1e-300, 1e-9, -1e-9, 0.5 * np.log(2), -0.5 * np.log(2), 20.0, -20.0, 707.9,
               -707.9, 750.0, -750.0, 1e6, -1e6]  # fmt: skip
    return np.concatenate([special, rng.normal(0, 3, 4000), rng.uniform(-40, 40, 4000)])


def test_sigmoid_matches_the_libm_formula_to_a_few_ulp_and_saturates():
    x = _values()
    out, bits = np.empty_like(x), np.empty(x.shape, np.int64)
    kernels.sigmoid_into(x, out, bits)
    with np.errstate(over="ignore"):
        ref = 1.0 / (1.0 + np.exp(-x))
    # exp within 1 ulp, then the addition's and the division's rounding: measured at most 4 ulp from the libm-based
    # value; absolutely below 1e-300 where the clamp at |x| = 708 keeps exp finite (sigmoid(-750) is 3e-308, not 0)
    assert np.all(np.abs(out - ref) <= 5 * np.spacing(ref) + 1e-300)
    assert out[x == 750.0][0] == 1.0 and out[x == -750.0][0] < 1e-300
    inplace = x.copy()
    kernels.sigmoid_into(inplace, inplace, bits)
    assert np.array_equal(inplace, out)  # out may be x


def test_tanh_matches_numpy_to_3e_16_absolute_keeps_the_sign_and_saturates():
    x = _values()
    out, bits = np.empty_like(x), np.empty(x.shape, np.int64)
    kernels.tanh_into(x, out, bits)
    assert np.max(np.abs(out - np.tanh(x))) < 3e-16
    assert np.array_equal(np.signbit(out[x != 0]), np.signbit(x[x != 0]))
    assert out[x == 1e6][0] == 1.0 and out[x == -1e6][0] == -1.0
    assert np.all(np.abs(out) <= 1.0)


def test_nan_passes_through_the_activations_as_in_torch():
    x = np.array([np.nan, 1.0, np.nan, -2.0])
    for f in (kernels.sigmoid_into, kernels.tanh_into):
        out = np.empty_like(x)
        f(x, out, np.empty(4, np.int64))
        assert np.isnan(out[[0, 2]]).all() and np.isfinite(out[[1, 3]]).all()


@pytest.mark.parametrize("n_in", [1, 3, 4, 7, 64])
def test_linear_adds_the_terms_of_each_output_in_input_order(n_in):
    """The four-input blocking changes the loads, not the arithmetic: the result is bit-identical to adding
    ``w[i, o] · x[i]`` one input at a time from the bias (the order torch's twin tests hold it to)."""
    rng = np.random.default_rng(n_in)
    wt, b, x = rng.normal(size=(n_in, 9)), rng.normal(size=9), rng.normal(size=(3, n_in))
    out = np.empty((3, 9))
    kernels.linear(wt, b, x, out, False)
    ref = np.tile(b, (3, 1))
    for i in range(n_in):
        ref = ref + wt[i] * x[:, i : i + 1]
    assert np.array_equal(out, ref)


def test_recurrent_kernels_refuse_a_scratch_buffer_too_short_to_hold_their_gates():
    h = 8
    x, state, y = np.zeros((1, 5)), np.zeros((1, h)), np.zeros((1, h))
    with pytest.raises(ValueError, match="lstm_scratch"):
        kernels.lstm_layer(np.zeros((5 + h, 4 * h)), np.zeros(4 * h), x, state, state.copy(), np.zeros(4 * h),
                           np.ones(h), np.zeros(h), y)  # fmt: skip
    with pytest.raises(ValueError, match="gru_scratch"):
        kernels.gru_layer(np.zeros((5, 3 * h)), np.zeros(3 * h), np.zeros((h, 3 * h)), np.zeros(3 * h), x, state,
                          np.zeros(3 * h), np.zeros(3 * h), np.ones(h), np.zeros(h), y)  # fmt: skip
    kernels.lstm_layer(np.zeros((5 + h, 4 * h)), np.zeros(4 * h), x, state, state.copy(), kernels.lstm_scratch(h),
                       np.ones(h), np.zeros(h), y)  # fmt: skip
    assert np.allclose(y, 0.0)  # zero weights: h = sigmoid(0) * tanh(0) = 0
