"""Perturbation wrappers: what each changes (and leaves alone), reproducibility, recorded arguments."""

from __future__ import annotations

from pathlib import Path

import gymnasium
import numpy as np
import pytest
from helpers_env import drive, install_imported, reference, toy_file

import imubench  # noqa: F401 - registers the env ids
from imubench.envs import ExtraNoise, GyroBias, MagneticDisturbance, NoMagnetometer, SensorDropout, TrialEnv

S, T = 3, 240


@pytest.fixture()
def toy(tmp_path: Path):
    return toy_file(tmp_path / "toy.h5", n_segments=S, n_samples=T, splits={"test": 2})


def observations(env: gymnasium.Env, seed: int | None = 0, trial: int = 0) -> dict[str, np.ndarray]:
    """Every observation of one episode, stacked per channel ``(T, S, 3)`` (the final repeat dropped)."""
    seen = drive(env, lambda k, _obs: np.ones((S, 4)), seed=seed, options={"trial": trial})
    return {c: np.stack([o[c] for o in seen["obs"][:-1]]) for c in ("acc", "gyr", "mag", "dt")}


def test_sensor_dropout_zeroes_exactly_the_span(toy) -> None:
    clean = observations(TrialEnv(toy))
    env = SensorDropout(TrialEnv(toy), rate_hz=0.0, spans=[("seg1", 1.0, 2.0)])
    got = observations(env)
    span = np.zeros(T, bool)
    span[60:120] = True
    for c in ("acc", "gyr", "mag"):
        assert not got[c][span, 1].any()
        np.testing.assert_array_equal(got[c][~span, 1], clean[c][~span, 1])
        np.testing.assert_array_equal(got[c][:, [0, 2]], clean[c][:, [0, 2]])
    np.testing.assert_array_equal(got["dt"], clean["dt"])


def test_random_dropout_only_drops_whole_segment_rows_of_chosen_channels(toy) -> None:
    clean = observations(TrialEnv(toy))
    got = observations(SensorDropout(TrialEnv(toy), rate_hz=0.5, duration_s=(0.2, 0.5), channels=("gyr",)))
    dropped = ~got["gyr"].any(axis=-1)
    assert dropped.any() and not dropped.all()
    np.testing.assert_array_equal(got["gyr"][~dropped], clean["gyr"][~dropped])
    np.testing.assert_array_equal(got["acc"], clean["acc"])


def test_magnetic_disturbance_changes_only_mag_within_the_magnitude(toy) -> None:
    clean = observations(TrialEnv(toy))
    got = observations(MagneticDisturbance(TrialEnv(toy), rate_hz=0.5, magnitude=(0.5, 0.8), duration_s=(0.5, 1.0)))
    np.testing.assert_array_equal(got["acc"], clean["acc"])
    np.testing.assert_array_equal(got["gyr"], clean["gyr"])
    offset = np.linalg.norm(got["mag"].astype(np.float64) - clean["mag"], axis=-1)
    assert (offset > 0.1).any() and (offset < 1e-6).any()
    # Overlapping events add up; one event is at most 0.8.
    assert offset.max() <= 0.8 * 4


def test_magnetic_disturbance_is_off_without_magnetometer(toy) -> None:
    got = observations(MagneticDisturbance(TrialEnv(toy, use_magnetometer=False), rate_hz=2.0))
    assert not got["mag"].any()


def test_fixed_gyro_bias_is_added_to_every_sample(toy) -> None:
    clean = observations(TrialEnv(toy))
    got = observations(GyroBias(TrialEnv(toy), bias=[0.01, -0.02, 0.03]))
    np.testing.assert_allclose(got["gyr"] - clean["gyr"], np.broadcast_to([0.01, -0.02, 0.03], (T, S, 3)), atol=1e-6)
    np.testing.assert_array_equal(got["acc"], clean["acc"])


def test_random_gyro_bias_is_constant_within_an_episode_and_redrawn_per_episode(toy) -> None:
    clean = observations(TrialEnv(toy))
    env = GyroBias(TrialEnv(toy), std=0.05)
    a = observations(env, seed=1)["gyr"] - clean["gyr"]
    b = observations(env, seed=None)["gyr"] - clean["gyr"]
    np.testing.assert_allclose(a, np.broadcast_to(a[0], a.shape), atol=1e-6)
    assert np.abs(a[0] - b[0]).max() > 1e-4


def test_extra_noise_has_the_requested_std(toy) -> None:
    clean = observations(TrialEnv(toy))
    got = observations(ExtraNoise(TrialEnv(toy), acc_std=0.02, gyr_std=0.0, mag_std=0.05))
    assert np.std(got["acc"] - clean["acc"]) == pytest.approx(0.02, rel=0.1)
    assert np.std(got["mag"] - clean["mag"]) == pytest.approx(0.05, rel=0.1)
    np.testing.assert_array_equal(got["gyr"], clean["gyr"])


def test_no_magnetometer_zeroes_mag_and_says_so(toy) -> None:
    env = NoMagnetometer(TrialEnv(toy))
    obs, info = env.reset(seed=0)
    assert not obs["mag"].any() and obs["acc"].any()
    assert info["use_magnetometer"] is False and info["trial_spec"].use_magnetometer is False
    assert env.get_wrapper_attr("trial_spec").use_magnetometer is False
    assert not observations(env)["mag"].any()


@pytest.mark.parametrize(
    "wrap",
    [
        lambda e, seed: MagneticDisturbance(e, rate_hz=0.5, seed=seed),
        lambda e, seed: SensorDropout(e, rate_hz=0.5, seed=seed),
        lambda e, seed: GyroBias(e, seed=seed),
        lambda e, seed: ExtraNoise(e, seed=seed),
    ],
)
def test_wrappers_are_reproducible(toy, wrap) -> None:
    # A seeded reset reproduces the perturbation, independent of the wrapper's own seed ...
    a = observations(wrap(TrialEnv(toy), None), seed=5)
    b = observations(wrap(TrialEnv(toy), None), seed=5)
    c = observations(wrap(TrialEnv(toy), None), seed=6)
    # ... and without a seeded reset, the wrapper's seed does.
    d = observations(wrap(TrialEnv(toy), 11), seed=None)
    e = observations(wrap(TrialEnv(toy), 11), seed=None)
    for ch in ("acc", "gyr", "mag"):
        np.testing.assert_array_equal(a[ch], b[ch])
        np.testing.assert_array_equal(d[ch], e[ch])
    assert any(not np.array_equal(a[ch], c[ch]) for ch in ("acc", "gyr", "mag"))


def test_stacked_wrappers_draw_independently(toy) -> None:
    clean = observations(TrialEnv(toy))
    env = ExtraNoise(ExtraNoise(TrialEnv(toy), acc_std=0.01, gyr_std=0, mag_std=0), acc_std=0.01, gyr_std=0, mag_std=0)
    noise = observations(env)["acc"] - clean["acc"]
    # Two independent N(0, 0.01) draws add to std 0.01·√2; perfectly correlated ones would give 0.02.
    assert np.std(noise) == pytest.approx(0.01 * np.sqrt(2), rel=0.1)


def test_perturbations_never_change_the_score(toy) -> None:
    ref = reference(toy, toy.split("test")[0])
    env = SensorDropout(GyroBias(MagneticDisturbance(TrialEnv(toy), rate_hz=1.0)), rate_hz=1.0)
    seen = drive(env, lambda k, _obs: ref[k], seed=0, options={"trial": 0})
    assert max(abs(r) for r in seen["rewards"]) == 0.0


def test_wrappers_record_their_arguments_and_rebuild_from_the_spec(isolated_home: Path) -> None:
    install_imported("cip-ergowear", n_samples=40)
    env = gymnasium.make("imubench/CIPErgowear-v0", trials=1)
    wrapped = GyroBias(SensorDropout(env, rate_hz=0.3, spans=[("pelvis", 0.1, 0.3)], seed=4), std=0.02, seed=9)
    kwargs = [w.kwargs for w in wrapped.spec.additional_wrappers if w.name in ("SensorDropout", "GyroBias")]
    assert kwargs == [
        {"rate_hz": 0.3, "duration_s": (0.5, 3.0), "spans": [("pelvis", 0.1, 0.3)], "channels": ("acc", "gyr", "mag"),
         "segments": None, "seed": 4},
        {"std": 0.02, "bias": None, "seed": 9},
    ]  # fmt: skip
    rebuilt = gymnasium.make(wrapped.spec)
    a, b = wrapped.reset(seed=2)[0], rebuilt.reset(seed=2)[0]
    for ch in a:
        np.testing.assert_array_equal(a[ch], b[ch])


def test_bad_wrapper_arguments_are_rejected(toy) -> None:
    env = TrialEnv(toy)
    with pytest.raises(ValueError, match="rate_hz"):
        SensorDropout(env, rate_hz=-1)
    with pytest.raises(KeyError, match="unknown segment 'knee'"):
        SensorDropout(env, spans=[("knee", 0.0, 1.0)])
    with pytest.raises(ValueError, match="stop_s > start_s"):
        SensorDropout(env, spans=[("seg0", 2.0, 1.0)])
    with pytest.raises(ValueError, match="channels"):
        SensorDropout(env, channels=("pos",))
    with pytest.raises(ValueError, match=r"shape \(3,\) or \(3, 3\)"):
        GyroBias(env, bias=[0.1, 0.2])
    with pytest.raises(ValueError, match="magnitude"):
        MagneticDisturbance(env, magnitude=(2.0, 1.0))
    with pytest.raises(ValueError, match="standard deviations"):
        ExtraNoise(env, acc_std=-0.1)
    with pytest.raises(TypeError, match="Dict observations"):
        GyroBias(gymnasium.make("CartPole-v1"))
