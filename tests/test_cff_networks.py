"""The filter-hybrid (CFF) networks: untrained = the filter, streaming = whole trial, feedback stabilisers."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

pytest.importorskip("imubench.training", reason="the training pipeline (issue 14) is not in this checkout")

import baselines  # noqa: E402, F401  (registers the estimators)
from baselines.cff.estimators import CFF  # noqa: E402
from baselines.cff.networks import FeedbackCFF  # noqa: E402
from baselines.filters.madgwick import madgwick  # noqa: E402
from imubench.estimators import TrialSpec, estimator_info, make_estimator, run_trial  # noqa: E402
from imubench.metrics import qad  # noqa: E402
from imubench.training import TrainConfig, read_provenance, train  # noqa: E402
from imubench.training.estimator import segment_set  # noqa: E402


@pytest.fixture(scope="module")
def small():  # type: ignore[no-untyped-def]
    import imubench

    return imubench.load_dataset("synth-mtwawinda", scale="small")


def _inputs(tr, n: int) -> dict[str, torch.Tensor]:  # type: ignore[no-untyped-def]
    f = {k: torch.from_numpy(np.asarray(getattr(tr, k)[:n], np.float64))[None] for k in ("acc", "gyr", "mag")}
    return {**f, "dt": torch.from_numpy(tr.dt()[:n])[None], "valid": torch.ones(1, n, dtype=torch.bool)}


@pytest.mark.parametrize("name", CFF)
def test_untrained_network_leaves_the_filter_output_unchanged(name: str, small) -> None:  # type: ignore[no-untyped-def]
    info = estimator_info(name)
    assert info.family == "hybrid-cff"
    tr = small.trial(small.split("test")[0])
    n = min(100, tr.n_samples)
    est = make_estimator(name)
    module = est.build_module(tuple(tr.segments), TrainConfig()).double().eval()
    inputs = _inputs(tr, n)
    acc, gyr, mag = (inputs[k][0].numpy() for k in ("acc", "gyr", "mag"))
    extra = est.prepare(acc, gyr, mag, inputs["dt"][0].numpy())
    inputs.update({k: torch.from_numpy(v)[None] for k, v in extra.items()})
    with torch.no_grad():
        out, _ = module(inputs, None)
    spec = TrialSpec(tuple(tr.segments), tr.fs, small.name)
    ref = run_trial(make_estimator("madgwick-marg"), acc, gyr, mag, inputs["dt"][0].numpy(), spec)
    # Detached: the numba filter's own output; feedback: the torch twin from the torch TRIAD start.
    assert np.max(qad(out[0].numpy(), ref)) < 1e-7


@pytest.fixture(scope="module")
def trained(small, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:  # type: ignore[no-untyped-def]
    """Each CFF model after one short epoch on the small dataset (windows of 40 samples)."""
    out = {}
    cfg = TrainConfig(epochs=1, batch_size=16, window=40, warmup_epochs=0.0)
    for name in CFF:
        params = {"hidden": 8} | ({"graph_hidden": 8} if name.startswith("tgcn") else {})
        res = train(name, small, cfg, out_dir=tmp_path_factory.mktemp(name), model_params=params, log=None)
        out[name] = res.weights_path
    return out


@pytest.mark.parametrize("name", CFF)
def test_trained_models_pass_check_estimator(name: str, small, trained: dict[str, Path]) -> None:  # type: ignore[no-untyped-def]
    from imubench.estimators.checks import check_estimator

    est = make_estimator(name, weights=str(trained[name]))
    report = check_estimator(est, small, max_samples=80)
    assert report.passed, str(report)
    tr = small.trial(small.split("test")[0])
    spec = TrialSpec(tuple(tr.segments), tr.fs, small.name)
    args = (tr.acc.astype(float), tr.gyr.astype(float), tr.mag.astype(float), tr.dt())
    q = run_trial(est, *args, spec)
    plain = run_trial(make_estimator("madgwick-marg"), *args, spec)
    # Training moved the residual away from zero, unless one epoch only made validation worse: then the
    # untrained network (epoch 0, exactly the filter) is what was kept.
    best_epoch = read_provenance(trained[name])["training"]["best_epoch"]
    assert best_epoch > 0 or "feedback" in name  # the detached networks learn within the epoch
    if best_epoch > 0:
        assert np.max(qad(q, plain)) > 1e-6
    else:
        assert np.max(qad(q, plain)) < 1e-6
    # Every hybrid streams through its numpy twin (the feedback ones: the whole loop in one compiled kernel).
    est.reset(spec)
    assert est._stepper is not None
    stepped = np.stack([est.step(*(x[k] for x in args[:3]), float(args[3][k])) for k in range(tr.n_samples)])
    est.reset(spec)
    assert np.abs(stepped - est.estimate(*args)).max() < 1e-10


def _feedback(small, **kw):  # type: ignore[no-untyped-def]
    segs = tuple(small.segments)
    defaults = {"hidden": 8, "graph_hidden": 8, "dropout": 0.0, "beta": 0.041, "learn_gain": True,
                "max_angle": None, "tbptt": None}  # fmt: skip
    torch.manual_seed(0)
    m = FeedbackCFF("lstm", len(segs), segment_set(segs).parents, **(defaults | kw)).double()
    with torch.no_grad():  # a non-zero residual so the feedback path matters
        m.head.weight.normal_(std=0.05)
        m.head.bias.normal_(std=0.01)
    return m.eval()  # batch norm with running statistics: a batch of one trial


def test_feedback_gradients_reach_the_gain_and_tbptt_cuts_them(small) -> None:  # type: ignore[no-untyped-def]
    tr = small.trial(small.split("train")[0])
    inputs = _inputs(tr, 30)
    for tbptt in (None, 10):
        m = _feedback(small, tbptt=tbptt)
        record: list[dict[str, torch.Tensor]] = []
        out, _ = m(inputs, None, record=record)
        out[:, -1].sum().backward()  # a loss on the last sample only
        assert m.log_beta.grad is not None and float(m.log_beta.grad.abs()) > 0
        reach = [r["q"].grad is not None and float(r["q"].grad.abs().sum()) > 0 for r in record[:-1]]
        if tbptt is None:
            assert all(reach)  # through every step of the feedback loop
        else:
            assert not any(reach[:20]) and all(reach[20:])  # only the last (partial) segment of 10 steps


def test_feedback_residual_is_bounded(small) -> None:  # type: ignore[no-untyped-def]
    tr = small.trial(small.split("train")[0])
    m = _feedback(small, max_angle=math.radians(0.1))
    with torch.no_grad():
        m.head.bias.fill_(10.0)  # far beyond the bound
        record: list[dict[str, torch.Tensor]] = []
        m(_inputs(tr, 20), None, record=record)
    r = torch.stack([x["r"] for x in record])
    assert float(r.abs().max()) <= math.radians(0.1) + 1e-15
    assert float(r.abs().max()) > 0.99 * math.radians(0.1)


def test_detached_prepare_is_the_numba_filter_and_streams(small) -> None:  # type: ignore[no-untyped-def]
    from baselines.filters.base import initial_orientation

    tr = small.trial(small.split("test")[0])
    acc, gyr, mag = (np.asarray(x, np.float64) for x in (tr.acc, tr.gyr, tr.mag))
    est = make_estimator("lstm-mg-detach", filter_beta=0.2)
    q = est.prepare(acc, gyr, mag, tr.dt())["q_filter"]
    np.testing.assert_array_equal(q, madgwick(acc, gyr, mag, tr.dt(), initial_orientation(acc[0], mag[0], True),
                                              beta=0.2))  # fmt: skip


def test_feedback_output_path_is_not_fed_back(small) -> None:  # type: ignore[no-untyped-def]
    """A constant on the output path rotates every estimate by that constant and leaves the fed-back state (the
    filter) alone: the same constant fed back would be integrated into a drift."""
    from baselines.cff.networks import correct

    tr = small.trial(small.split("train")[0])
    m = _feedback(small, max_angle=math.radians(0.04), output_path=True).double()
    plain = _feedback(small, max_angle=math.radians(0.04)).double()
    c = torch.tensor([0.05, -0.02, 0.03], dtype=torch.float64)
    with torch.no_grad():
        for net in (m, plain):  # no input-dependent output: the two differ only by the constant
            net.head.weight.zero_()
            net.head.bias.zero_()
        m.head.bias.view(-1, 6)[:, 3:] = c  # output correction only; the fed-back part stays zero
        q, state = m(_inputs(tr, 30), None)
        q_plain, state_plain = plain(_inputs(tr, 30), None)
    assert torch.allclose(state["q"], state_plain["q"], atol=1e-12)  # the loop is the filter's
    assert torch.allclose(q, correct(q_plain, c.expand_as(q_plain[..., :3])), atol=1e-12)
    stepper = m.eval().numpy_stepper()
    arrays = {k: np.ascontiguousarray(v[0].numpy()) for k, v in _inputs(tr, 30).items() if k != "valid"}
    assert np.abs(stepper.sequence(arrays) - q[0].numpy()).max() < 1e-12


def test_feedback_training_windows_start_where_the_filter_is(small) -> None:  # type: ignore[no-untyped-def]
    """``prepare_training``'s ``q_start``: an untrained loop started there in the middle of a trial continues the
    plain filter exactly (a window does not restart from TRIAD); the whole trial starts at its TRIAD start."""
    from baselines.filters.base import initial_orientation
    from baselines.filters.madgwick import madgwick

    tr = small.trial(small.split("train")[0])
    acc, gyr, mag = (np.asarray(getattr(tr, k), np.float64) for k in ("acc", "gyr", "mag"))
    dt = tr.dt()
    est = make_estimator("lstm-mg-feedback")
    q_start = est.prepare_training(acc, gyr, mag, dt)["q_start"]
    q0 = initial_orientation(acc[0], mag[0], True)
    plain = madgwick(acc, gyr, mag, dt, q0, beta=0.041)
    assert np.array_equal(q_start[0], q0) and np.array_equal(q_start[1:], plain[:-1])
    module = est.build_module(tuple(tr.segments), TrainConfig()).double().eval()  # zero outputs: the filter
    k, n = 40, 30
    window = {key: v[:, k : k + n] for key, v in _inputs(tr, k + n).items()}
    window["q_start"] = torch.from_numpy(q_start[k : k + n])[None]
    with torch.no_grad():
        q, _ = module(window, None)
    assert np.max(qad(q[0].numpy(), plain[k : k + n])) < 1e-8  # the torch twin: round-off from the numba filter
