"""The detached hybrids on the IMU-only filter (lstm/tgcn-mi-detach): untrained = madgwick-imu, parent-relative
features on known poses, the slow offset path causal (prefix check) and streamed, step = estimate."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

pytest.importorskip("imubench.training", reason="the training pipeline (issue 14) is not in this checkout")

import baselines  # noqa: E402, F401  (registers the estimators)
from baselines.cff import kernels as cff_kernels  # noqa: E402
from baselines.cff.estimators import CFF_MI, WEIGHTS  # noqa: E402
from baselines.cff.networks import CHANNELS, parent_relative, running_mean  # noqa: E402
from imubench import rotations_torch as rt  # noqa: E402
from imubench.data.segments import SEGMENT_SETS  # noqa: E402
from imubench.errors import ParameterError  # noqa: E402
from imubench.estimators import TrialSpec, make_estimator, run_trial  # noqa: E402
from imubench.metrics import qad  # noqa: E402
from imubench.training import TrainConfig, read_provenance, train  # noqa: E402

OPTIONS = [
    {"features": "world", "offset_path": False},
    {"features": "parent", "offset_path": False},
    {"features": "world", "offset_path": True},
    {"features": "parent", "offset_path": True, "offset_tau_s": 1e6},
]


@pytest.fixture(scope="module")
def small():  # type: ignore[no-untyped-def]
    import imubench

    return imubench.load_dataset("synth-mtwawinda", scale="small")


def _args(tr):  # type: ignore[no-untyped-def]
    return tr.acc.astype(float), tr.gyr.astype(float), tr.mag.astype(float), tr.dt()


def _inputs(est, tr, n: int) -> dict[str, torch.Tensor]:  # type: ignore[no-untyped-def]
    acc, gyr, mag, dt = (x[:n] for x in _args(tr))
    arrays = {"acc": acc, "gyr": gyr, "mag": mag, "dt": dt} | est.prepare(acc, gyr, mag, dt)
    return {k: torch.from_numpy(np.asarray(v, np.float64))[None] for k, v in arrays.items()} | {
        "valid": torch.ones(1, n, dtype=torch.bool)
    }


# --- the filter base ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", CFF_MI)
@pytest.mark.parametrize("options", OPTIONS)
def test_untrained_network_is_the_imu_filter(name: str, options: dict, small) -> None:  # type: ignore[no-untyped-def]
    """Every head starts at zero (the fast residual, the offset proposal, the constant): the estimate is exactly
    ``madgwick-imu``'s output, the epoch-0 candidate the trainer relies on."""
    tr = small.trial(small.split("test")[0])
    n = min(150, tr.n_samples)
    est = make_estimator(name, **options)
    module = est.build_module(tuple(tr.segments), TrainConfig()).double().eval()
    inputs = _inputs(est, tr, n)
    with torch.no_grad():
        out, _ = module(inputs, None)
    spec = TrialSpec(tuple(tr.segments), tr.fs, small.name)
    ref = run_trial(make_estimator("madgwick-imu"), *(x[:n] for x in _args(tr)), spec)
    assert np.max(qad(out[0].numpy(), ref)) < 1e-7
    marg = run_trial(make_estimator("madgwick-marg"), *(x[:n] for x in _args(tr)), spec)
    assert np.max(qad(ref, marg)) > 1e-3  # the base really is the IMU filter, not the MARG one


def test_options_are_checked() -> None:
    with pytest.raises(ParameterError, match="features"):
        make_estimator("lstm-mi-detach", features="local")
    with pytest.raises(ParameterError, match="offset_tau_s"):
        make_estimator("lstm-mi-detach", offset_tau_s=0.0)
    with pytest.raises(ParameterError, match="offset_tau_s"):
        make_estimator("lstm-mi-detach", offset_tau_s=math.inf)  # the provenance JSON holds no inf


def test_mg_detach_network_is_unchanged() -> None:
    """The options live on the new estimators only: lstm-mg-detach keeps its parameters (shipped weights load)."""
    segments = SEGMENT_SETS["ergowear"].segments
    module = make_estimator("lstm-mg-detach").build_module(segments, TrainConfig())
    assert module.input.linear.in_features == len(segments) * CHANNELS
    assert module.head.out_features == len(segments) * 3
    assert "offset_tau_s" not in make_estimator("lstm-mg-detach").get_params()


# --- parent-relative features ---------------------------------------------------------------------------------
@pytest.mark.parametrize("set_name", ["ergowear", "mtwawinda"])
def test_parent_relative_orientation_of_a_t_pose_is_the_identity(set_name: str) -> None:
    """All segments with one world orientation (a T-pose, turned and tilted as a whole): every segment's
    orientation in its parent's frame is the identity (the root's too, by definition), torch and numba."""
    parents = SEGMENT_SETS[set_name].parents
    s = len(parents)
    q = rt.from_rotvec(torch.tensor([0.3, -0.2, 1.1], dtype=torch.float64)).expand(2, s, 4)  # (T=2, S, 4)
    rel = parent_relative(q, parents)
    assert torch.allclose(rel, rt.identity((2, s), dtype=torch.float64), atol=1e-15)
    out = np.zeros((2, s, CHANNELS + 6))
    cff_kernels.parent_features_sequence(np.ascontiguousarray(q.numpy()), np.asarray(parents, np.int64), out,
                                         CHANNELS)  # fmt: skip
    np.testing.assert_allclose(out[..., CHANNELS:], np.tile([1.0, 0, 0, 0, 1.0, 0], (2, s, 1)), atol=1e-15)


def test_parent_relative_orientation_of_a_bent_elbow() -> None:
    """A forearm turned 90° about z relative to its upper arm (the rest in T-pose) reads that turn in its
    parent's frame, and its hand (turned with it) reads the identity; numba equals torch."""
    seg = SEGMENT_SETS["ergowear"]
    parents = seg.parents
    fore, hand = seg.index("right_forearm"), seg.index("right_hand")
    base = rt.from_rotvec(torch.tensor([0.0, 0.4, 0.0], dtype=torch.float64))
    bend = rt.from_rotvec(torch.tensor([0.0, 0.0, math.pi / 2], dtype=torch.float64))
    q = base.expand(len(parents), 4).clone()
    q[fore] = q[hand] = rt.multiply(base, bend)
    rel = parent_relative(q, parents)
    assert torch.allclose(rel[fore], bend, atol=1e-15)
    assert torch.allclose(rel[hand], rt.identity((), dtype=torch.float64), atol=1e-15)
    out = np.zeros((len(parents), CHANNELS + 6))
    cff_kernels.parent_features(np.ascontiguousarray(q.numpy()), np.asarray(parents, np.int64), out, CHANNELS)
    np.testing.assert_allclose(out[:, CHANNELS:], rt.to_6d(rel).numpy(), atol=1e-15)


# --- the slow offset path -------------------------------------------------------------------------------------
def _proposals(t: int = 400, s: int = 3, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    gen = torch.Generator().manual_seed(seed)
    p = torch.randn(1, t, s, 3, generator=gen, dtype=torch.float64)
    dt = torch.full((1, t), 1 / 60, dtype=torch.float64)
    dt[0, 100:130] = 0.05  # time-step dropout: longer gaps weigh more
    return p, dt


@pytest.mark.parametrize("tau", [0.5, 30.0, math.inf])
def test_running_mean_is_causal_and_the_weighted_mean(tau: float) -> None:
    p, dt = _proposals()
    m, (num, den) = running_mean(p, dt, tau)
    for k in (1, 7, 128, 129, 250):  # prefixes inside the first block, at and across its end
        mk, _ = running_mean(p[:, :k], dt[:, :k], tau)
        assert torch.allclose(mk, m[:, :k], rtol=0, atol=1e-14)
    # The direct weighted mean: weights dt_i · exp(-(time_t - time_i) / tau).
    time = torch.cumsum(dt[0], 0)
    t = 300
    w = dt[0, : t + 1] * torch.exp(-(time[t] - time[: t + 1]) / tau)
    direct = (w[:, None, None] * p[0, : t + 1]).sum(0) / w.sum()
    assert torch.allclose(m[0, t], direct, atol=1e-12)
    # A constant proposal is its own mean from the first sample on; carried state continues exactly.
    const = torch.full_like(p, 0.25)
    assert torch.allclose(running_mean(const, dt, tau)[0], const, atol=1e-14)
    m1, state = running_mean(p[:, :150], dt[:, :150], tau)
    m2, _ = running_mean(p[:, 150:], dt[:, 150:], tau, state)
    assert torch.allclose(torch.cat([m1, m2], 1), m, atol=1e-13)
    # The numba twin (what step and estimate run) agrees.
    y = np.ascontiguousarray(torch.cat([torch.zeros_like(p[0]), p[0]], -1).numpy())
    slow = np.zeros((p.shape[1], p.shape[2], 3))
    cff_kernels.slow_offset_sequence(y, np.zeros((p.shape[2], 3)), dt[0].numpy().copy(), tau, np.zeros((3, 3)),
                                     np.zeros(1), slow)  # fmt: skip
    np.testing.assert_allclose(slow, m[0].numpy(), rtol=0, atol=1e-13)


def test_time_constant_sets_how_fast_the_mean_forgets() -> None:
    """A proposal that jumps from 0 to 1 after 60 s: with tau = 10 s the mean has moved ~1 - e^-1 after 10 s
    more, with the cumulative mean (tau = inf) only 10/70."""
    t = 70 * 60
    dt = torch.full((1, t), 1 / 60, dtype=torch.float64)
    p = torch.zeros(1, t, 1, 3, dtype=torch.float64)
    p[:, 3600:] = 1.0
    k = 3600 + 600 - 1
    fast, _ = running_mean(p, dt, 10.0)
    slow, _ = running_mean(p, dt, math.inf)
    assert abs(float(fast[0, k, 0, 0]) - (1 - math.exp(-1))) < 0.01
    assert abs(float(slow[0, k, 0, 0]) - 10 / 70) < 1e-9


@pytest.mark.parametrize("name", CFF_MI)
def test_offset_proposal_head_gets_a_gradient_at_the_start(name: str, small) -> None:  # type: ignore[no-untyped-def]
    """The zero-initialised head still learns: the loss's gradient reaches its proposal rows from the first step."""
    tr = small.trial(small.split("train")[0])
    est = make_estimator(name, features="parent", offset_path=True)
    module = est.build_module(tuple(tr.segments), TrainConfig(dropout=0.0)).double().train()
    inputs = _inputs(est, tr, 60)
    out, _ = module(inputs, None)
    target = rt.multiply(out.detach(), rt.from_rotvec(torch.tensor([0.1, 0.0, 0.0], dtype=torch.float64)))
    rt.qad(out, target).mean().backward()
    grad = module.head.weight.grad.reshape(-1, 6, module.head.in_features)  # (S or 1, fast 3 + proposal 3, H)
    assert float(grad[:, 3:].abs().sum()) > 0
    assert float(grad[:, :3].abs().sum()) > 0


# --- trained estimators: the contract -------------------------------------------------------------------------
TRAINED = {
    "lstm-parent-offset": ("lstm-mi-detach", {"hidden": 8, "features": "parent", "offset_path": True,
                                              "offset_tau_s": 0.5}),
    "tgcn-parent-offset": ("tgcn-mi-detach", {"hidden": 8, "graph_hidden": 8, "features": "parent",
                                              "offset_path": True, "offset_tau_s": 0.5}),
    "lstm-world": ("lstm-mi-detach", {"hidden": 8}),
}  # fmt: skip


@pytest.fixture(scope="module")
def trained(small, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:  # type: ignore[no-untyped-def]
    """Each configuration after one short epoch on the small dataset (full trials, so the slow path sees them)."""
    cfg = TrainConfig(epochs=1, batch_size=16, warmup_epochs=0.0)
    out = {}
    for key, (name, params) in TRAINED.items():
        res = train(name, small, cfg, out_dir=tmp_path_factory.mktemp(key), model_params=params, log=None)
        out[key] = res.weights_path
    return out


@pytest.mark.parametrize("key", sorted(TRAINED))
def test_trained_models_pass_check_estimator_and_step_equals_estimate(key: str, small, trained) -> None:  # type: ignore[no-untyped-def]
    from imubench.estimators.checks import check_estimator

    name, _ = TRAINED[key]
    est = make_estimator(name, weights=str(trained[key]))
    report = check_estimator(est, small, max_samples=80)
    assert report.passed, str(report)
    tr = small.trial(small.split("test")[0])
    spec = TrialSpec(tuple(tr.segments), tr.fs, small.name)
    args = _args(tr)
    est.reset(spec)
    assert est._stepper is not None  # the numpy twin, not the torch module
    whole = est.estimate(*args)
    est.reset(spec)
    stepped = np.stack([est.step(args[0][k], args[1][k], args[2][k], float(args[3][k])) for k in range(tr.n_samples)])
    assert np.abs(stepped - whole).max() < 1e-10  # as for lstm-mg-detach (the filter streams to rounding)
    # The torch module (the training path) agrees with the numpy twin.
    with torch.no_grad():
        ref, _ = est._module(_inputs(est, tr, tr.n_samples), None)
    assert np.abs(ref[0].numpy() - whole).max() < 1e-10
    if read_provenance(trained[key])["training"]["best_epoch"] > 0:
        plain = run_trial(make_estimator("madgwick-imu"), *args, spec)
        assert np.max(qad(whole, plain)) > 1e-6  # training moved the correction away from the filter


@pytest.mark.parametrize("key", ["lstm-parent-offset", "tgcn-parent-offset"])
def test_offset_path_prefix_check(key: str, small, trained) -> None:  # type: ignore[no-untyped-def]
    """Causality of the whole-trial run: the first k samples alone give exactly the first k outputs."""
    name, _ = TRAINED[key]
    est = make_estimator(name, weights=str(trained[key]))
    tr = small.trial(small.split("test")[0])
    spec = TrialSpec(tuple(tr.segments), tr.fs, small.name)
    args = _args(tr)
    est.reset(spec)
    whole = est.estimate(*args)
    for k in (1, 2, 50, tr.n_samples // 2, tr.n_samples - 1):
        est.reset(spec)
        assert np.array_equal(est.estimate(*(x[:k] for x in args)), whole[:k]), k


# --- shipped weights --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", CFF_MI)
@pytest.mark.parametrize("dataset", ["synth-ergowear", "synth-mtwawinda"])
def test_shipped_weights_are_small_and_say_what_they_are(name: str, dataset: str) -> None:
    path = WEIGHTS / name / f"{dataset}.pt"
    if not path.exists():
        pytest.skip(f"no shipped weights for {name} on {dataset}")
    assert path.stat().st_size < 1_000_000
    prov = read_provenance(path)
    assert prov["model"]["name"] == name
    assert prov["trained_on"] == [f"{dataset}:train"] and prov["selected_on"] == [f"{dataset}:val"]
    assert make_estimator(name).has_weights_for(dataset)
