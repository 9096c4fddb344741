"""TrialEnv: gymnasium 1.x conformance, scoring, bad actions, no reference leaks, registered ids."""

from __future__ import annotations

import warnings
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import check_env
from helpers_env import drive, install_imported, reference, synth_available, synth_small, toy_file

import imubench  # noqa: F401 - registers the env ids
from imubench import metrics
from imubench import rotations as rot
from imubench.data import DatasetNotFoundError
from imubench.data.catalog import DATASETS
from imubench.data.toy import write_toy_dataset
from imubench.envs import ENV_IDS, InvalidActionError, TrialEnv
from imubench.envs._score import score_step

# The only check_env warnings a TrialEnv may raise: unbounded observation Boxes (readings have no true
# bound) and, for an env built without gymnasium.make, that alternative render modes cannot be tested.
EXPECTED_WARNINGS = ("infinity", "not having a spec")


def run_check_env(env: gymnasium.Env) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    unexpected = [str(w.message) for w in caught if not any(e in str(w.message) for e in EXPECTED_WARNINGS)]
    assert not unexpected, unexpected


@pytest.fixture()
def toy(tmp_path: Path):
    return toy_file(tmp_path / "toy.h5", n_segments=4, n_samples=50)


def test_check_env_passes_on_a_raw_trial_env(toy) -> None:
    run_check_env(TrialEnv(toy))


def test_spaces_and_first_observation(toy) -> None:
    env = TrialEnv(toy, split="test")
    obs, info = env.reset(seed=1, options={"trial": "subject01_walk_1"})
    trial = toy.trial("subject01_walk_1")
    assert env.action_space.shape == (4, 4) and env.action_space.dtype == np.float32
    assert set(obs) == {"acc", "gyr", "mag", "dt"}
    for ch in ("acc", "gyr", "mag"):
        assert obs[ch].dtype == np.float32 and obs[ch].shape == (4, 3)
        np.testing.assert_array_equal(obs[ch], getattr(trial, ch)[0])
    assert obs["dt"].dtype == np.float64 and obs["dt"][0] == pytest.approx(1 / 60)
    assert info["trial"] == "subject01_walk_1" and info["subject"] == "subject01"
    assert info["segments"] == toy.segments and info["fs"] == 60.0 and info["n_samples"] == 50
    assert (info["dataset"], info["dataset_version"], info["dataset_sha256"]) == (toy.name, toy.version, toy.sha256)
    assert info["trial_spec"] == env.trial_spec and info["trial_spec"].segments == toy.segments


def test_reference_action_scores_zero_and_sign_or_scale_does_not_matter(toy) -> None:
    env = TrialEnv(toy)
    ref = reference(toy, "subject02_walk_1")
    for transform in (lambda q: q, lambda q: -q, lambda q: 3.0 * q):
        seen = drive(env, lambda k, _obs, f=transform: f(ref[k]), options={"trial": "subject02_walk_1"})
        assert len(seen["rewards"]) == ref.shape[0]
        assert max(abs(r) for r in seen["rewards"]) < 1e-7
        assert seen["infos"][-1]["summary"]["qad_mean_deg"] < 1e-5


def test_exact_reference_scores_exactly_zero(toy) -> None:
    env = TrialEnv(toy)
    ref = reference(toy, "subject01_walk_1")
    seen = drive(env, lambda k, _obs: ref[k], options={"trial": "subject01_walk_1"})
    assert all(r == 0.0 for r in seen["rewards"])


def test_conjugate_action_scores_the_known_value(toy) -> None:
    env = TrialEnv(toy)
    tid = "subject01_walk_1"
    ref = rot.normalize(reference(toy, tid))
    seen = drive(env, lambda k, _obs: rot.conjugate(ref[k]), options={"trial": tid})
    # <q, q*> = w² - |v|² = cos θ for a rotation by θ, so QAD(q*, q) = 2·arccos|cos θ|.
    theta = 2 * np.arctan2(np.linalg.norm(ref[..., 1:], axis=-1), np.abs(ref[..., 0]))
    expected = 2 * np.arccos(np.abs(np.cos(theta)))
    rewards = np.array(seen["rewards"])
    np.testing.assert_allclose(rewards, -expected.mean(axis=1), atol=1e-6)
    assert rewards.mean() < -0.1  # a clearly non-zero error
    summary = seen["infos"][-1]["summary"]
    assert summary["qad_mean_deg"] == pytest.approx(np.degrees(expected).mean(), abs=1e-4)
    assert summary["qad_std_deg"] == pytest.approx(np.degrees(expected).std(), abs=1e-4)
    assert summary["qad_rmse_deg"] == pytest.approx(np.sqrt(np.mean(np.degrees(expected) ** 2)), abs=1e-4)


def test_info_qad_and_reward_agree_with_metrics_qad(toy) -> None:
    env = TrialEnv(toy)
    rng = np.random.default_rng(0)
    actions = rng.normal(size=(50, 4, 4))
    tid = "subject02_walk_1"
    seen = drive(env, lambda k, _obs: actions[k], options={"trial": tid})
    expected = metrics.qad(actions, reference(toy, tid))
    got = np.array([i["qad_deg"] for i in seen["infos"]])
    np.testing.assert_allclose(got, np.degrees(expected), atol=1e-9)
    np.testing.assert_allclose(seen["rewards"], -expected.mean(axis=1), atol=1e-12)
    assert [i["sample"] for i in seen["infos"]] == list(range(50))


def test_score_kernel_matches_metrics_near_zero_and_pi() -> None:
    rng = np.random.default_rng(3)
    ref = rot.normalize(rng.normal(size=(64, 4)))
    tiny = rot.from_rotvec(rng.normal(size=(64, 3)) * 1e-7)
    half = rot.from_axis_angle(rng.normal(size=(64, 3)), np.pi - 1e-6)
    for est in (rot.multiply(ref, tiny), rot.multiply(ref, half), 5.0 * rng.normal(size=(64, 4)), -ref):
        err = np.empty(64)
        status, _, mean = score_step(np.ascontiguousarray(est), ref, np.ones(64, bool), err)
        assert status == 0
        np.testing.assert_allclose(err, metrics.qad(est, ref), atol=1e-12, rtol=0)
        assert mean == pytest.approx(err.mean())


@pytest.mark.parametrize(
    ("action", "message"),
    [
        (np.ones((4, 3)), "shape"),
        (np.ones((5, 4)), "shape"),
        (np.ones(16), "shape"),
        (np.where(np.eye(4, dtype=bool)[:, :1], np.nan, 1.0) * np.ones((4, 4)), "non-finite"),
        (np.full((4, 4), np.inf), "non-finite"),
        (np.vstack([np.ones((3, 4)), np.zeros((1, 4))]), "zero-norm"),
    ],
)
def test_bad_actions_raise_clear_errors_and_do_not_advance(toy, action: np.ndarray, message: str) -> None:
    env = TrialEnv(toy)
    env.reset(seed=0)
    with pytest.raises(InvalidActionError, match=message):
        env.step(action)
    _, _, _, _, info = env.step(np.ones((4, 4)))
    assert info["sample"] == 0


def test_zero_norm_error_names_the_segment(toy) -> None:
    env = TrialEnv(toy)
    env.reset(seed=0)
    action = np.ones((4, 4))
    action[2] = 0
    with pytest.raises(InvalidActionError, match=r"segment 2 \('seg2'\) at sample 0"):
        env.step(action)


def test_step_before_reset_and_after_the_end_needs_reset(toy) -> None:
    env = TrialEnv(toy)
    with pytest.raises(ResetNeeded):
        env.step(np.ones((4, 4)))
    seen = drive(env, lambda k, _obs: np.ones((4, 4)), seed=0)
    assert seen["truncated"] == [False] * 49 + [True] and not any(seen["terminated"])
    with pytest.raises(ResetNeeded, match="over"):
        env.step(np.ones((4, 4)))


def test_last_step_carries_the_summary_and_repeats_the_last_observation(toy) -> None:
    env = TrialEnv(toy)
    seen = drive(env, lambda k, _obs: np.ones((4, 4)), options={"trial": 0})
    assert all("summary" not in i for i in seen["infos"][:-1])
    summary = seen["infos"][-1]["summary"]
    assert summary["trial"] == env.trial_ids[0] and summary["n_samples"] == 50 and summary["n_nan"] == 0
    assert set(summary["qad_mean_deg_per_segment"]) == set(toy.segments)
    for ch in ("acc", "gyr", "mag", "dt"):
        np.testing.assert_array_equal(seen["obs"][-1][ch], seen["obs"][-2][ch])


def test_record_episode_statistics_works_on_top(toy) -> None:
    env = gymnasium.wrappers.RecordEpisodeStatistics(TrialEnv(toy))
    seen = drive(env, lambda k, _obs: np.ones((4, 4)), seed=0)
    last = seen["infos"][-1]
    assert last["episode"]["l"] == 50 and "summary" in last
    assert last["episode"]["r"] == pytest.approx(sum(seen["rewards"]))


def test_reference_never_reaches_observations_or_early_info(tmp_path: Path) -> None:
    # Two files identical except the reference from sample 20 on: everything an estimator sees before the
    # action for sample 20 is in must be identical.
    a = toy_file(tmp_path / "a.h5", n_segments=2, n_samples=40, splits={"test": 1})
    trial = a.trial(a.split("test")[0])
    trial.quat[20:] = rot.normalize(np.random.default_rng(1).normal(size=trial.quat[20:].shape)).astype(np.float32)
    from imubench.data.format import DatasetMeta, DatasetWriter

    meta = DatasetMeta(name=a.name, version=a.version, fs=a.fs, segments=a.segments, splits=a.meta.splits,
                       provenance=a.meta.provenance)  # fmt: skip
    with DatasetWriter(tmp_path / "b.h5", meta) as w:
        w.add(trial)
    runs = [drive(TrialEnv(p), lambda k, _obs: np.ones((2, 4)), seed=0) for p in (tmp_path / "a.h5", tmp_path / "b.h5")]
    for oa, ob in zip(runs[0]["obs"], runs[1]["obs"], strict=True):
        for ch in oa:
            np.testing.assert_array_equal(oa[ch], ob[ch])
    ia, ib = (dict(r["reset_info"]) for r in runs)
    assert ia.pop("dataset_sha256") != ib.pop("dataset_sha256")  # the file's identity, not its content
    assert ia == ib
    assert not any(isinstance(v, np.ndarray | float) and k != "fs" for k, v in ia.items())
    for k in range(20):
        np.testing.assert_array_equal(runs[0]["infos"][k]["qad_deg"], runs[1]["infos"][k]["qad_deg"])
    assert not np.array_equal(runs[0]["infos"][25]["qad_deg"], runs[1]["infos"][25]["qad_deg"])


def test_observations_are_fresh_arrays_without_a_base(toy) -> None:
    env = TrialEnv(toy)
    obs, _ = env.reset(seed=0)
    obs2, *_ = env.step(np.ones((4, 4)))
    for ch in obs:
        assert obs[ch].base is None and not np.shares_memory(obs[ch], obs2[ch])
    obs["acc"][:] = 99.0  # mutating what we were given must not corrupt the recording
    obs3, _ = env.reset(seed=0)
    assert not np.any(obs3["acc"] == 99.0)


def test_trial_selection_by_id_index_and_seeded_order(toy) -> None:
    env = TrialEnv(toy, split="test")
    assert env.reset(options={"trial": 1})[1]["trial"] == env.trial_ids[1]
    with pytest.raises(KeyError, match="Did you mean 'subject01_walk_1'"):
        env.reset(options={"trial": "subject01_walk_2"})
    with pytest.raises(IndexError):
        env.reset(options={"trial": 5})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"start": 3})
    first = [env.reset(seed=7)[1]["trial"]] + [env.reset()[1]["trial"] for _ in range(3)]
    assert sorted(first[:2]) == env.trial_ids  # one pass visits every trial once
    again = [env.reset(seed=7)[1]["trial"]] + [env.reset()[1]["trial"] for _ in range(3)]
    assert first == again


def test_trials_kwarg_restricts_the_episodes(toy) -> None:
    assert TrialEnv(toy, trials=1).trial_ids == [toy.split("test")[0]]
    assert TrialEnv(toy, trials=["subject02_walk_1"]).trial_ids == ["subject02_walk_1"]
    with pytest.raises(KeyError, match="not in split 'test'"):
        TrialEnv(toy, trials=["subject00_walk_1"])  # a train trial
    with pytest.raises(KeyError, match="no split 'val'"):
        TrialEnv(toy, split="val")


def test_without_magnetometer_the_readings_are_zero(toy) -> None:
    env = TrialEnv(toy, use_magnetometer=False)
    obs, info = env.reset(seed=0)
    assert not obs["mag"].any() and obs["acc"].any()
    assert info["use_magnetometer"] is False and info["trial_spec"].use_magnetometer is False


def test_ansi_render(toy) -> None:
    env = TrialEnv(toy, render_mode="ansi")
    env.reset(options={"trial": "subject01_walk_1"})
    env.step(np.ones((4, 4)))
    assert "subject01_walk_1 sample 1/50" in env.render()
    with pytest.raises(ValueError, match="render_mode"):
        TrialEnv(toy, render_mode="human")


def test_nan_reference_rows_are_skipped_not_nan_rewards(tmp_path: Path) -> None:
    from imubench.data import Trial
    from imubench.data.format import DatasetMeta, DatasetWriter
    from imubench.data.toy import toy_trial

    trial: Trial = toy_trial(n_samples=10, segments=("a", "b"), trial_id="t_walk_1", subject="t")
    trial.quat[3, 0] = np.nan
    trial.quat[4] = np.nan
    meta = DatasetMeta(name="nan", version="1", fs=60.0, segments=("a", "b"), splits={"test": ["t_walk_1"]})
    with DatasetWriter(tmp_path / "n.h5", meta) as w:
        w.add(trial)
    ref = np.nan_to_num(trial.quat.astype(np.float64), nan=0.5)
    seen = drive(TrialEnv(tmp_path / "n.h5"), lambda k, _obs: rot.conjugate(ref[k]), seed=0)
    assert all(np.isfinite(seen["rewards"])) and seen["rewards"][4] == 0.0
    info = seen["infos"][3]
    assert info["scored"].tolist() == [False, True] and info["qad_deg"][0] == 0.0 and info["qad_deg"][1] > 0
    assert all(i["scored"].all() for j, i in enumerate(seen["infos"]) if j not in (3, 4))
    assert seen["rewards"][3] == pytest.approx(-np.radians(seen["infos"][3]["qad_deg"][1]))
    assert seen["infos"][-1]["summary"]["n_nan"] == 3


# ----------------------------------------------------------------------------------------------------
# Registered ids
# ----------------------------------------------------------------------------------------------------


def test_every_catalog_dataset_has_a_registered_id() -> None:
    expected = {"imubench/SynthErgowear-v0", "imubench/SynthMTwAwinda-v0", "imubench/CIPErgowear-v0",
                "imubench/CIPMTwAwinda-v0", "imubench/BROAD-v0"}  # fmt: skip
    assert set(ENV_IDS) == expected
    for env_id, name in ENV_IDS.items():
        spec = gymnasium.spec(env_id)
        assert spec.kwargs["dataset"] == name and DATASETS[name].env_id == env_id
        assert spec.max_episode_steps is None  # a trial ends truncated at its last sample, not by a TimeLimit


@pytest.mark.parametrize("name", ["cip-ergowear", "cip-mtwawinda", "broad"])
def test_absent_imported_data_says_how_to_get_it(isolated_home: Path, name: str) -> None:
    env_id = DATASETS[name].env_id
    with pytest.raises(DatasetNotFoundError, match=rf"{env_id}.*imubench import {name}"):
        gymnasium.make(env_id)


@pytest.mark.parametrize("name", ["cip-ergowear", "cip-mtwawinda"])
def test_check_env_on_registered_cip_ids_with_stand_in_data(isolated_home: Path, name: str) -> None:
    install_imported(name)
    env_id = DATASETS[name].env_id
    env = gymnasium.make(f"imubench:{env_id}", split="test", trials=1, use_magnetometer=False)
    assert env.unwrapped.spec.kwargs["trials"] == 1 and env.unwrapped.use_magnetometer is False
    assert env.observation_space["acc"].shape == (DATASETS[name].n_segments, 3)
    run_check_env(env.unwrapped)


def test_scale_is_rejected_for_real_datasets(isolated_home: Path) -> None:
    install_imported("cip-ergowear")
    with pytest.raises(ValueError, match="has no scale"):
        gymnasium.make("imubench/CIPErgowear-v0", scale="small")


@pytest.mark.parametrize("name", ["synth-ergowear", "synth-mtwawinda"])
def test_check_env_on_registered_synthetic_ids(name: str) -> None:
    ds = synth_small(name)
    env = gymnasium.make(f"imubench:{DATASETS[name].env_id}", split="test", scale="small")
    assert env.unwrapped.dataset.sha256 == ds.sha256
    run_check_env(env.unwrapped)


def test_check_env_on_broad_when_present(isolated_home: Path, broad_dir: Path) -> None:
    try:
        from imubench.data.importers.broad import import_broad
    except ImportError as err:
        pytest.skip(f"BROAD importer not importable yet: {err}")
    from imubench.data.catalog import dataset_path

    import_broad(broad_dir, dataset_path("broad"), progress=False)
    env = gymnasium.make("imubench:imubench/BROAD-v0", trials=2)
    assert env.unwrapped.n_segments == 1
    run_check_env(env.unwrapped)


def test_synthetic_reference_action_scores_zero() -> None:
    if not synth_available():
        pytest.skip("the synthetic datasets (imubench.data.synth.generate_dataset) are not available yet")
    ds = synth_small("synth-mtwawinda")
    env = TrialEnv(ds, trials=1)
    ref = reference(ds, env.trial_ids[0])
    seen = drive(env, lambda k, _obs: ref[k], seed=0)
    assert max(abs(r) for r in seen["rewards"]) == 0.0


def test_a_path_with_unknown_name_gets_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(KeyError, match="neither a known dataset name"):
        TrialEnv("no-such-dataset")
    write_toy_dataset(tmp_path / "x.h5", splits={"test": 1}, n_samples=10)
    assert TrialEnv(str(tmp_path / "x.h5")).trial_ids == ["subject00_walk_1"]
