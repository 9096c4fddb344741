"""The training pipeline: recipe, schedule, optimizer step, augmentations, losses, loop, resume, weights files.

Everything runs on the small synthetic MTw dataset with tiny networks (a few seconds each); no full training.
"""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
import torch

import imubench
from imubench import metrics
from imubench import rotations_torch as rt
from imubench.errors import ImubenchError, InputError, ProblemsError
from imubench.estimators import TrialSpec
from imubench.training import TrainConfig, load_weights, save_weights, train
from imubench.training.augment import (
    augment,
    heading_turn,
    rotation_offset,
    sensor_dropout,
    sensor_noise,
    strength,
    timestep_dropout,
)  # fmt: skip
from imubench.training.config import recipe
from imubench.training.data import TrialTensors, collate, cut_windows, load_split
from imubench.training.layers import Dense, GraphConv, NormAct, Recurrent
from imubench.training.loop import carried_steps, make_optimizer, train_step
from imubench.training.losses import LOSSES, qad_loss
from imubench.training.schedule import cosine_warmup_lr

TINY = {
    "lstm": {"hidden": 8},
    "gru": {"hidden": 8},
    "tgcn": {"graph_hidden": 4, "hidden": 6},
    "comp-lstm": {"hidden": 8},
    "comp-gru": {"hidden": 8},
    "comp-tgcn": {"graph_hidden": 4, "hidden": 6},
}


@pytest.fixture(scope="module")
def small():
    return imubench.load_dataset("synth-mtwawinda", scale="small")


@pytest.fixture(scope="module")
def tiny_weights(small, tmp_path_factory):
    """One epoch of every learned baseline, tiny, on the small dataset: real weights files to load."""
    out = {}
    for name, params in TINY.items():
        d = tmp_path_factory.mktemp(name)
        cfg = TrainConfig(epochs=1, batch_size=64)
        out[name] = train(name, small, cfg, out_dir=d, model_params=params, log=None).weights_path
    return out


def _random_trial(t: int = 200, s: int = 3, seed: int = 0) -> TrialTensors:
    g = torch.Generator().manual_seed(seed)
    q = rt.normalize(torch.randn((t, s, 4), generator=g))
    return TrialTensors(id="x", acc=torch.randn((t, s, 3), generator=g), gyr=torch.randn((t, s, 3), generator=g),
                        mag=torch.randn((t, s, 3), generator=g), quat=q, dt=torch.full((t,), 1 / 60))  # fmt: skip


# --- the recipe ---------------------------------------------------------------------------------------------
def test_default_recipe_is_the_papers():
    c = TrainConfig()
    assert (c.epochs, c.batch_size, c.window, c.loss, c.output) == (25, 64, None, "qad", "quat")
    assert (c.lr, c.lr_min, c.weight_decay, c.clip_value, c.dropout) == (2e-3, 1e-5, 1e-5, 0.2, 0.2)
    assert c.augment and c.use_magnetometer


def test_recipe_rejects_every_bad_field_at_once():
    with pytest.raises(ProblemsError) as err:
        TrainConfig(epochs=0, loss="l1", output="axis", window=-2, dropout=1.5)
    assert len(err.value.problems) == 5
    assert "loss must be one of" in str(err.value)
    with pytest.raises(ProblemsError, match="unknown recipe key 'epoch'"):
        TrainConfig.from_dict({"epoch": 3})


def test_cosine_schedule_warms_up_then_anneals_to_the_floor():
    total, warm = 75, 3
    lrs = [cosine_warmup_lr(k, total, warm, 2e-3, 1e-5) for k in range(total)]
    assert lrs[:warm] == pytest.approx([2e-3 / 3, 4e-3 / 3, 2e-3])
    assert lrs[warm] == pytest.approx(2e-3)
    assert lrs[-1] == pytest.approx(1e-5)
    assert all(a >= b for a, b in zip(lrs[warm:], lrs[warm + 1 :], strict=False))
    mid = warm + (total - 1 - warm) // 2
    p = (mid - warm) / (total - 1 - warm)
    assert lrs[mid] == pytest.approx(1e-5 + (2e-3 - 1e-5) * 0.5 * (1 + math.cos(math.pi * p)))


def test_optimizer_is_adamw_with_decay_and_gradients_are_value_clipped(small):
    module = imubench.make_estimator("lstm", hidden=4).build_module(small.segments, TrainConfig())
    opt = make_optimizer(module, TrainConfig())
    assert isinstance(opt, torch.optim.AdamW) and opt.param_groups[0]["weight_decay"] == 1e-5
    items = load_split(small, "train")[:4]

    def huge(pred, target, mask):  # gradients far beyond the clip range
        return 1e4 * qad_loss(pred, target, mask)

    train_step(module, opt, items, huge, lr=1e-3, clip_value=0.2)
    grads = torch.cat([p.grad.flatten() for p in module.parameters() if p.grad is not None])
    assert grads.abs().max() == pytest.approx(0.2)
    assert opt.param_groups[0]["lr"] == 1e-3


def test_micro_batches_accumulate_the_whole_batch_gradient(small):
    items = load_split(small, "train")[:6]
    grads = []
    for micro in (None, 2):
        torch.manual_seed(0)
        module = imubench.make_estimator("gru", hidden=4).build_module(small.segments, TrainConfig()).eval()
        opt = torch.optim.SGD(module.parameters(), lr=0.0)  # eval mode: no dropout, fixed batch norm
        loss, n = train_step(module, opt, items, qad_loss, lr=0.0, clip_value=1e9, micro_batch=micro)
        grads.append(torch.cat([p.grad.flatten() for p in module.parameters() if p.grad is not None]))
    assert torch.allclose(grads[0], grads[1], atol=1e-6)


def _eval_module(name, small, seed=0):
    torch.manual_seed(seed)
    return imubench.make_estimator(name, hidden=4).build_module(small.segments, TrainConfig()).eval()


@pytest.mark.parametrize("name", ["lstm", "comp-gru"])
def test_carried_windows_equal_the_whole_trial_step_when_one_window_holds_the_trial(name, small):
    """carry_state: a window as long as the batch is one ordinary optimizer step (same loss, same gradient)."""
    items = load_split(small, "train")[:3]
    grads, losses = [], []
    for carried in (False, True):
        module = _eval_module(name, small)
        opt = torch.optim.SGD(module.parameters(), lr=0.0)
        if carried:
            loss, n, steps = carried_steps(module, opt, items, 10**6, qad_loss, lambda i: 0.0, 1e9)
            assert steps == 1
        else:
            loss, n = train_step(module, opt, items, qad_loss, lr=0.0, clip_value=1e9)
        grads.append(torch.cat([p.grad.flatten() for p in module.parameters() if p.grad is not None]))
        losses.append(loss)
    assert losses[1] == pytest.approx(losses[0], rel=1e-6)
    assert torch.allclose(grads[0], grads[1], atol=1e-7)


def test_carried_windows_carry_the_state_and_cut_its_gradient(small):
    """carry_state: one step per window, in order; each window's forward starts from the last window's end
    state (so its outputs are the whole-trial outputs), and no gradient flows back across a window."""
    items = load_split(small, "train")[:2]
    module = _eval_module("lstm", small)
    seen = []
    original = module.forward

    def spy(inputs, state):
        seen.append(state)
        return original(inputs, state)

    module.forward = spy
    opt = torch.optim.SGD(module.parameters(), lr=0.0)
    t = collate(items).n_steps
    lrs = []
    _, n, steps = carried_steps(module, opt, items, 40, qad_loss, lambda i: lrs.append(i) or 0.0, 1e9)
    assert steps == math.ceil(t / 40) == len(seen) and lrs == list(range(steps))
    assert seen[0] is None and all(s is not None for s in seen[1:])

    def tensors(state):  # every tensor of a nested state (dicts, tuples, lists)
        if isinstance(state, torch.Tensor):
            yield state
        elif isinstance(state, dict | tuple | list):
            for v in state.values() if isinstance(state, dict) else state:
                yield from tensors(v)

    assert all(list(tensors(s)) and not any(x.requires_grad for x in tensors(s)) for s in seen[1:])
    module.forward = original
    with torch.no_grad():  # the carried outputs are the whole-trial outputs, window after window
        whole, _ = module(collate(items).inputs, None)
        state, parts = None, []
        for start in range(0, t, 40):
            pred, state = module(collate(items).window(start, start + 40).inputs, state)
            parts.append(pred)
    assert torch.allclose(torch.cat(parts, dim=1), whole, atol=1e-5)
    assert n == collate(items).n_valid


def test_carried_windows_leave_out_a_one_sample_tail(small):
    """A last window of one real sample (batch norm cannot normalise it in training) is skipped, not a crash."""
    items = load_split(small, "train")[:1]
    module = imubench.make_estimator("lstm", hidden=4).build_module(small.segments, TrainConfig()).train()
    opt = torch.optim.SGD(module.parameters(), lr=0.0)
    _, n, steps = carried_steps(module, opt, items, items[0].n_samples - 1, qad_loss, lambda i: 0.0, 1e9)
    assert steps == 1 and n == int(torch.isfinite(items[0].quat[:-1]).all(-1).sum())


def test_carry_state_needs_a_window_and_no_micro_batch(small, tmp_path):
    with pytest.raises(ProblemsError, match="carry_state needs a window"):
        TrainConfig(carry_state=True)
    with pytest.raises(ProblemsError, match="carry_state must be true or false"):
        TrainConfig(window=50, carry_state="yes")
    with pytest.raises(InputError, match="micro_batch and carry_state"):
        train("lstm", small, TrainConfig(window=50, carry_state=True), out_dir=tmp_path, micro_batch=2, log=None)


def test_a_field_added_later_leaves_earlier_records_and_run_keys_as_they_were():
    """carry_state (added after weights shipped) is left out of a recipe's dict at its default, so a shipped
    provenance's recipe, an earlier checkpoint's recipe and the run-folder keys derived from them are unchanged."""
    from imubench.training.config import ADDED_FIELDS

    prov = load_weights(imubench.make_estimator("lstm").weights_for("synth-mtwawinda"))[1]
    assert not set(ADDED_FIELDS) & set(prov["recipe"])  # written before the field existed
    assert TrainConfig.from_dict(prov["recipe"]).to_dict() == prov["recipe"]
    assert "carry_state" not in recipe("cpu").to_dict()
    carried = recipe("cpu", window=200, carry_state=True)
    assert carried.to_dict()["carry_state"] is True and carried.key() != recipe("cpu", window=200).key()
    assert carried.differences(recipe("cpu")) == {"window": 200, "carry_state": True}


def test_carry_state_trains_and_is_recorded_in_the_command(small, tmp_path):
    cfg = TrainConfig(epochs=1, batch_size=8, window=40, carry_state=True)
    out = train("lstm", small, cfg, out_dir=tmp_path, model_params={"hidden": 4}, log=None)
    training = out.provenance["training"]
    assert "--set carry_state=True" in out.provenance["command"] and "--window 40" in out.provenance["command"]
    assert training["optimizer_steps"] > training["epochs_run"] * math.ceil(len(small.split("train")) / 8)
    assert math.isfinite(training["best_val_qad_deg"])


# --- layers: every hidden layer is followed by batch norm, ReLU and dropout ------------------------------------
@pytest.mark.parametrize("name", sorted(TINY))
def test_hidden_layers_are_followed_by_batchnorm_relu_dropout(name, small):
    module = imubench.make_estimator(name, **TINY[name]).build_module(small.segments, TrainConfig(dropout=0.2))
    blocks = [m for m in module.modules() if isinstance(m, Dense | GraphConv | Recurrent)]
    assert blocks, "no hidden layers found"
    posts = []
    for block in blocks:
        posts += list(block.posts) if isinstance(block, Recurrent) else [block.post]
    for post in posts:
        assert isinstance(post, NormAct)
        assert isinstance(post.norm.bn, torch.nn.BatchNorm1d) and isinstance(post.act, torch.nn.ReLU)
        assert post.drop.p == 0.2
    # Every linear map is a hidden layer's (inside a block) except exactly the output head.
    inside = {id(m) for b in blocks for m in b.modules()}
    outputs = [m for m in module.modules() if isinstance(m, torch.nn.Linear) and id(m) not in inside]
    assert len(outputs) == 1 and outputs[0] is module.head if hasattr(module, "head") else module.backbone.head


def test_masked_batchnorm_ignores_padding():
    block = NormAct(4, dropout=0.0)
    x = torch.randn(2, 10, 4)
    valid = torch.ones(2, 10, dtype=torch.bool)
    valid[1, 6:] = False
    padded = x.clone()
    padded[1, 6:] = 1e6  # huge padding values would wreck unmasked statistics
    assert torch.allclose(block(x, valid)[valid], block(padded, valid)[valid])


# --- augmentations ---------------------------------------------------------------------------------------------
def test_strength_rises_every_epoch_to_one():
    s = [strength(e, 25) for e in range(25)]
    assert s[0] == pytest.approx(0.04) and s[-1] == 1.0 and all(a < b for a, b in zip(s, s[1:], strict=False))


def test_rotation_offset_is_consistent_between_readings_and_references():
    tr = _random_trial()
    out = rotation_offset(tr, 5.0, torch.Generator().manual_seed(1))
    # World-frame readings are unchanged: q' ⊗ v' ⊗ q'* == q ⊗ v ⊗ q*.
    for key in ("acc", "gyr", "mag"):
        assert torch.allclose(rt.rotate(out.quat, getattr(out, key)), rt.rotate(tr.quat, getattr(tr, key)), atol=1e-5)
    offset = torch.rad2deg(rt.qad(out.quat, tr.quat))
    assert float(offset.max()) <= 5.0 + 1e-3 and float(offset.max()) > 0.5
    assert torch.allclose(offset, offset[:1].expand_as(offset), atol=1e-3)  # one constant offset per segment


@pytest.mark.parametrize("gaussian_seed", [0, 1, 2, 3])
def test_sensor_noise_has_the_configured_standard_deviation(gaussian_seed):
    tr = _random_trial(t=20000)
    cfg = TrainConfig(noise_acc=0.05, noise_gyr=0.1, noise_mag=0.02)
    out = sensor_noise(tr, cfg, 1.0, torch.Generator().manual_seed(gaussian_seed))
    for key, std in (("acc", 0.05), ("gyr", 0.1), ("mag", 0.02)):
        d = getattr(out, key) - getattr(tr, key)
        assert float(d.std()) == pytest.approx(std, rel=0.03) and abs(float(d.mean())) < std / 20
    half = sensor_noise(tr, cfg, 0.5, torch.Generator().manual_seed(gaussian_seed))
    assert float((half.acc - tr.acc).std()) == pytest.approx(0.025, rel=0.03)


def test_sensor_dropout_zeroes_whole_sensors_at_the_given_rate():
    gen = torch.Generator().manual_seed(0)
    dropped = 0
    for k in range(400):
        out = sensor_dropout(_random_trial(t=20, s=5, seed=k), 0.3, gen)
        zero = (out.acc == 0).all(-1).all(0) & (out.gyr == 0).all(-1).all(0) & (out.mag == 0).all(-1).all(0)
        partial = (out.acc == 0).all(-1).any(0) & ~zero
        assert not partial.any()
        dropped += int(zero.sum())
    assert dropped / 2000 == pytest.approx(0.3, abs=0.03)


def test_timestep_dropout_removes_samples_and_keeps_the_clock():
    tr = _random_trial(t=1000)
    out = timestep_dropout(tr, 0.2, torch.Generator().manual_seed(0))
    assert 700 < out.n_samples < 900
    # Which samples were kept: the readings are random, so each kept row identifies its source index.
    index = {float(v): k for k, v in enumerate(tr.acc[:, 0, 0])}
    kept = torch.tensor([index[float(v)] for v in out.acc[:, 0, 0]])
    assert kept[0] == 0 and bool((torch.diff(kept) > 0).all())
    assert torch.equal(out.acc, tr.acc[kept]) and torch.equal(out.quat, tr.quat[kept])
    t_in = torch.cumsum(tr.dt.double(), 0)
    assert torch.allclose(torch.cumsum(out.dt.double(), 0), t_in[kept], atol=1e-5)  # same clock, gaps spanned


def test_augment_at_level_zero_is_the_identity_and_is_seeded():
    tr = _random_trial()
    assert augment(tr, TrainConfig(), 0.0, torch.Generator()) is tr
    a = augment(tr, TrainConfig(), 1.0, torch.Generator().manual_seed(5))
    b = augment(tr, TrainConfig(), 1.0, torch.Generator().manual_seed(5))
    assert torch.equal(a.acc, b.acc) and torch.equal(a.quat, b.quat)


def test_heading_turn_turns_the_reference_about_the_vertical_and_keeps_the_field(small):
    tr = load_split(small, "train")[0]
    out = heading_turn(tr, torch.Generator().manual_seed(3))
    q, q2 = tr.quat.double(), out.quat.double()
    turn = rt.multiply(q2, rt.conjugate(q))  # world-frame rotation from the old to the new orientation
    assert torch.allclose(turn[..., 1:3], torch.zeros_like(turn[..., 1:3]), atol=1e-5)  # about the vertical only
    assert torch.allclose(rt.canonical(turn), rt.canonical(turn[:1, :1]).expand_as(turn), atol=1e-5)  # one angle
    dots = [heading_turn(tr, torch.Generator().manual_seed(k)).quat.double()[0, 0] @ q[0, 0] for k in range(8)]
    angles = [float(2 * torch.arccos(d.abs().clamp(max=1))) for d in dots]
    assert max(angles) > 2.0 and len({round(a, 3) for a in angles}) == 8  # the whole circle, a new angle per draw
    # The world field seen by each segment is unchanged; gravity and the gyro need no change and get none.
    assert torch.allclose(rt.rotate(q2, out.mag.double()), rt.rotate(q, tr.mag.double()), atol=1e-5)
    assert torch.equal(out.acc, tr.acc) and torch.equal(out.gyr, tr.gyr)
    # Off by default, and left out of the recipe's record there (earlier runs' keys and records stay equal).
    plain = augment(tr, TrainConfig(augment=False), 0.0, torch.Generator())
    turned = augment(tr, TrainConfig(augment=False, heading_augment=True), 0.0, torch.Generator().manual_seed(3))
    assert plain is tr and torch.equal(turned.quat, out.quat)
    assert "heading_augment" not in TrainConfig().to_dict()
    assert TrainConfig(heading_augment=True).to_dict()["heading_augment"] is True


# --- data and losses ---------------------------------------------------------------------------------------------
def test_collate_pads_and_masks_missing_references():
    a, b = _random_trial(t=50), _random_trial(t=30, seed=1)
    quat = b.quat.clone()
    quat[5, 1] = float("nan")
    batch = collate([a, TrialTensors(**{**b.__dict__, "quat": quat})])
    assert batch.inputs["acc"].shape == (2, 50, 3, 3)
    assert batch.inputs["valid"][1].sum() == 30 and not batch.target_valid[1, 5, 1] and batch.target_valid[1, 5, 0]
    assert torch.isfinite(batch.target).all()
    assert len(cut_windows([a], 20)) == 3 and [w.n_samples for w in cut_windows([a], 20)] == [20, 20, 10]


def test_qad_loss_equals_the_metric_and_has_finite_gradients_at_zero_error():
    q = rt.normalize(torch.randn(4, 5, 3, 4, dtype=torch.float64))
    ref = rt.normalize(torch.randn(4, 5, 3, 4, dtype=torch.float64))
    mask = torch.ones(4, 5, 3, dtype=torch.bool)
    assert float(qad_loss(q, ref, mask)) == pytest.approx(float(np.mean(metrics.qad(q.numpy(), ref.numpy()))))
    same = q.clone().requires_grad_(True)
    qad_loss(same, q, mask).backward()
    assert torch.isfinite(same.grad).all()
    for name, fn in LOSSES.items():
        x = q.clone().requires_grad_(True)
        loss = fn(x, ref, mask)
        loss.backward()
        assert torch.isfinite(loss) and torch.isfinite(x.grad).all(), name
        assert float(fn(q, q, mask)) < 1e-6, name


# --- the loop ------------------------------------------------------------------------------------------------
def test_training_loss_decreases_on_small_data(small, tmp_path):
    cfg = TrainConfig(epochs=6, batch_size=16, augment=False, lr=5e-3)
    outcome = train("lstm", small, cfg, out_dir=tmp_path, model_params={"hidden": 16}, log=None)
    hist = outcome.provenance["training"]["history"]
    assert len(hist) == 6 and hist[-1]["train_loss"] < 0.8 * hist[0]["train_loss"]
    t = outcome.provenance["training"]
    assert t["best_val_loss"] == min(h["val_loss"] for h in hist)
    assert t["optimizer_steps"] == 6 * math.ceil(len(small.split("train")) / 16)


def test_resume_reproduces_an_uninterrupted_run(small, tmp_path):
    cfg = TrainConfig(epochs=3, batch_size=32)
    full = train("comp-gru", small, cfg, out_dir=tmp_path / "a", model_params={"hidden": 8}, log=None)
    train("comp-gru", small, cfg, out_dir=tmp_path / "b", model_params={"hidden": 8}, log=None, max_epochs=2)
    resumed = train("comp-gru", small, cfg, out_dir=tmp_path / "b", model_params={"hidden": 8}, log=None,
                    resume=True)  # fmt: skip
    a, _ = load_weights(full.weights_path)
    b, _ = load_weights(resumed.weights_path)
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    strip = [{k: v for k, v in h.items() if k != "seconds"} for h in full.provenance["training"]["history"]]
    assert strip == [{k: v for k, v in h.items() if k != "seconds"} for h in resumed.provenance["training"]["history"]]


def test_resume_refuses_a_checkpoint_of_another_recipe(small, tmp_path):
    train("lstm", small, TrainConfig(epochs=2), out_dir=tmp_path, model_params={"hidden": 4}, log=None, max_epochs=1)
    with pytest.raises(InputError, match="another recipe"):
        train("lstm", small, TrainConfig(epochs=2, loss="mse"), out_dir=tmp_path, model_params={"hidden": 4},
              log=None, resume=True)  # fmt: skip


def test_training_never_reads_the_test_split(small, tmp_path, monkeypatch):
    seen = []
    original = type(small).trial

    def spy(self, tid):
        seen.append(tid)
        return original(self, tid)

    monkeypatch.setattr(type(small), "trial", spy)
    monkeypatch.setattr("imubench.training.loop._SPLITS", {})  # read the file, not this process's cache
    train("gru", small, TrainConfig(epochs=1), out_dir=tmp_path, model_params={"hidden": 4}, log=None)
    assert seen and not set(seen) & set(small.split("test"))
    assert set(seen) == set(small.split("train")) | set(small.split("val"))


def test_provenance_records_release_recipe_and_splits(tiny_weights, small):
    _, prov = load_weights(tiny_weights["lstm"])
    assert prov["dataset"]["name"] == small.name and prov["dataset"]["sha256"] == small.sha256
    assert prov["splits"]["train"]["n_trials"] == len(small.split("train"))
    assert prov["recipe"] == TrainConfig(epochs=1).to_dict()
    assert prov["trained_on"] == [f"{small.name}:train"] and prov["model"]["hyperparameters"] == {
        "hidden": 8,
        "layers": 2,
    }
    for key in ("epochs_run", "optimizer_steps", "best_val_loss", "best_val_qad_deg", "wall_s"):
        assert key in prov["training"]
    assert "git_commit" in prov["environment"]


# --- estimators -----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(TINY))
def test_step_equals_estimate_and_check_estimator_passes(name, tiny_weights, small):
    est = imubench.make_estimator(name, weights=str(tiny_weights[name]))
    report = imubench.check_estimator(est, dataset=small, max_samples=80)
    assert report.passed, report
    tr = small.trial(small.split("test")[0])
    spec = TrialSpec(small.segments, small.fs, small.name)
    est.reset(spec)
    whole = est.estimate(tr.acc, tr.gyr, tr.mag, tr.dt())
    est.reset(spec)
    stepped = np.stack([est.step(tr.acc[k], tr.gyr[k], tr.mag[k], float(tr.dt()[k])) for k in range(tr.n_samples)])
    assert np.abs(whole - stepped).max() < 1e-10


# --- the numpy streaming step -----------------------------------------------------------------------------------
NUMPY_STEPPED = (*sorted(TINY), "lstm-mg-detach", "tgcn-mg-detach", "lstm-mg-feedback", "tgcn-mg-feedback")


@pytest.mark.parametrize("name", sorted(TINY))
def test_step_and_estimate_run_the_numpy_stepper_not_the_torch_module(name, tiny_weights, small, monkeypatch):
    est = imubench.make_estimator(name, weights=str(tiny_weights[name]))
    tr = small.trial(small.split("test")[0])
    spec = TrialSpec(small.segments, small.fs, small.name)
    est.reset(spec)
    whole = est.estimate(tr.acc, tr.gyr, tr.mag, tr.dt())
    est.reset(spec)
    assert est._stepper is not None

    def boom(*args, **kwargs):
        raise AssertionError("step ran the torch module")

    monkeypatch.setattr(est._module, "forward", boom)
    stepped = np.stack([est.step(tr.acc[k], tr.gyr[k], tr.mag[k], float(tr.dt()[k])) for k in range(50)])
    assert np.abs(whole[:50] - stepped).max() < 1e-12
    assert np.array_equal(est.estimate(tr.acc, tr.gyr, tr.mag, tr.dt()), whole)  # estimate: the stepper too
    with pytest.raises(ValueError, match="estimate expects acc, gyr, mag of shape"):
        est.estimate(tr.acc[:, :3], tr.gyr[:, :3], tr.mag[:, :3], tr.dt())
    with pytest.raises(ValueError, match="step expects acc, gyr, mag of shape"):
        est.step(tr.acc[0, :3], tr.gyr[0, :3], tr.mag[0, :3], 1 / 60)  # the kernels do no bounds checks


def test_loaded_networks_are_shared_in_a_process_until_the_weights_file_changes(tiny_weights, small, tmp_path):
    """The harness builds an estimator per job: the second one reuses the loaded network; a rewritten file (new
    mtime) or other hyperparameters load it again."""
    import os
    import shutil

    src = tiny_weights["lstm"]
    path = tmp_path / src.name
    shutil.copyfile(src, path)
    shutil.copyfile(src.with_suffix(".json"), path.with_suffix(".json"))
    spec = TrialSpec(small.segments, small.fs, small.name)
    first, second = (imubench.make_estimator("lstm", weights=str(path), **TINY["lstm"]) for _ in range(2))
    first.reset(spec)
    second.reset(spec)
    assert second._module is first._module
    stat = path.stat()
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))
    third = imubench.make_estimator("lstm", weights=str(path), **TINY["lstm"])
    third.reset(spec)
    assert third._module is not first._module
    tr = small.trial(small.split("test")[0])
    assert np.array_equal(third.estimate(tr.acc, tr.gyr, tr.mag, tr.dt()), first.estimate(tr.acc, tr.gyr, tr.mag,
                                                                                          tr.dt()))  # fmt: skip


def _randomised(name: str, segments: tuple[str, ...], seed: int = 0) -> torch.nn.Module:
    """The network of ``name`` (default sizes), float64, eval mode, with random weights and batch-norm statistics."""
    module = imubench.make_estimator(name).build_module(segments, TrainConfig()).double()
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in module.parameters():
            p.copy_(0.4 * torch.randn(p.shape, generator=gen, dtype=torch.float64))
        for m in module.modules():
            if isinstance(m, torch.nn.BatchNorm1d):
                m.running_mean.copy_(0.3 * torch.randn(m.running_mean.shape, generator=gen, dtype=torch.float64))
                m.running_var.copy_(0.5 + torch.rand(m.running_var.shape, generator=gen, dtype=torch.float64))
    return module.eval()


def _random_inputs(t: int, s: int) -> dict[str, torch.Tensor]:
    """Random float64 inputs ``(T, S, C)`` with the kernels' special branches: a zeroed magnetometer sample
    (TRIAD's tilt-only branch) and near-zero rotation vectors (from_rotvec's small-angle branch)."""
    gen = torch.Generator().manual_seed(1)
    acc = torch.randn(t, s, 3, generator=gen, dtype=torch.float64) + torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)
    gyr = 2.0 * torch.randn(t, s, 3, generator=gen, dtype=torch.float64)
    mag = torch.randn(t, s, 3, generator=gen, dtype=torch.float64)
    mag[5] = 0.0
    gyr[7, :2] = 1e-9
    dt = torch.full((t,), 1 / 60, dtype=torch.float64)
    q_filter = rt.normalize(torch.randn(t, s, 4, generator=gen, dtype=torch.float64))
    return {"acc": acc, "gyr": gyr, "mag": mag, "dt": dt, "q_filter": q_filter}


@pytest.mark.parametrize("name", NUMPY_STEPPED)
def test_numpy_sequence_equals_the_torch_modules_whole_trial_and_stepping(name):
    """``estimate``'s path: the stepper's ``sequence`` over a whole (random) trial equals the torch module's forward
    over it to 1e-12 and stepping a fresh stepper sample by sample exactly (the same kernels at every sample)."""
    from imubench.data.segments import SEGMENT_SETS

    segments = SEGMENT_SETS["ergowear"].segments
    module = _randomised(name, segments, seed=3)
    trial = _random_inputs(60, len(segments))
    with torch.no_grad():
        ref, _ = module({k: v[None] for k, v in trial.items()} | {"valid": torch.ones(1, 60, dtype=torch.bool)})
    arrays = {k: np.ascontiguousarray(v.numpy()) for k, v in trial.items()}
    whole = module.numpy_stepper().sequence(arrays)
    assert whole.shape == (60, len(segments), 4)
    assert np.abs(whole - ref[0].numpy()).max() < 1e-12
    stepper = module.numpy_stepper()
    one = [stepper.step({k: (float(v[k_]) if k == "dt" else v[k_]) for k, v in arrays.items()}) for k_ in range(60)]
    assert np.array_equal(whole, np.stack(one))


@pytest.mark.parametrize("name", NUMPY_STEPPED)
def test_numpy_stepper_equals_the_torch_modules_step(name):
    """Random weights and batch-norm statistics, the state carried over 40 samples (and through a pickle):
    the numpy stepper equals the torch module's single-sample forward to 1e-12."""
    from imubench.data.segments import SEGMENT_SETS

    segments = SEGMENT_SETS["mtwawinda"].segments
    module = _randomised(name, segments)
    stepper = module.numpy_stepper()
    assert stepper is not None
    t = 40
    acc, gyr, mag, dt, q_filter = _random_inputs(t, len(segments)).values()
    state, worst = None, 0.0
    for k in range(t):
        one = {"acc": acc[k], "gyr": gyr[k], "mag": mag[k], "dt": dt[k], "q_filter": q_filter[k]}
        with torch.no_grad():
            inputs = {key: v[None, None] for key, v in one.items()}
            inputs["valid"] = torch.ones(1, 1, dtype=torch.bool)
            ref, state = module(inputs, state)
        got = stepper.step({"acc": acc[k].numpy(), "gyr": gyr[k].numpy(), "mag": mag[k].numpy(), "dt": float(dt[k]),
                            "q_filter": q_filter[k].numpy()})  # fmt: skip
        worst = max(worst, float(np.abs(got - ref[0, 0].numpy()).max()))
        if k == 20:  # a pickled (or copied) stepper carries on from the same state
            stepper = pickle.loads(pickle.dumps(stepper))
    assert worst < 1e-12
    # A fresh stepper is a fresh state on the same extracted weights (cached on the module).
    a, b = (getattr(x, "backbone", x) for x in (module.numpy_stepper(), module.numpy_stepper()))
    if hasattr(a, "trunk"):
        a, b = a.trunk, b.trunk
        assert a.head is b.head and a.rnn is b.rnn
    else:  # the feedback loop: one stepper holds the filter's state beside the network's
        assert a.blocks is b.blocks
    assert a._state is not b._state


def test_numpy_weights_are_re_extracted_when_the_module_changes():
    from imubench.data.segments import SEGMENT_SETS

    module = _randomised("lstm", SEGMENT_SETS["ergowear"].segments)
    one = {k: np.ascontiguousarray(np.tile([0.1, 0.2, 0.9], (9, 1))) for k in ("acc", "gyr", "mag")} | {"dt": 0.02}
    before = module.numpy_stepper().step(one)
    with torch.no_grad():
        module.head.bias.add_(0.5)  # in place: the cached numpy weights are stale
    assert np.abs(module.numpy_stepper().step(one) - before).max() > 1e-3


def test_numpy_stepper_is_none_where_unsupported(small):
    est = imubench.make_estimator("lstm", hidden=4)
    assert est.build_module(small.segments, TrainConfig(output="6d")).double().eval().numpy_stepper() is None
    assert est.build_module(small.segments, TrainConfig()).double().train().numpy_stepper() is None
    comp = imubench.make_estimator("comp-gru", hidden=4).build_module(small.segments, TrainConfig(output="euler"))
    assert comp.double().eval().numpy_stepper() is None
    feedback = imubench.make_estimator("lstm-mg-feedback", hidden=4).build_module(small.segments, TrainConfig())
    assert feedback.double().train().numpy_stepper() is None  # training runs the torch loop


def test_weights_round_trip_with_weights_only(tmp_path):
    state = {"w": torch.randn(3, 4), "b": torch.arange(5)}
    path = save_weights(tmp_path / "m.pt", state, {"model": {"name": "x"}})
    loaded, prov = load_weights(path)
    assert all(torch.equal(loaded[k], state[k]) for k in state) and prov["model"] == {"name": "x"}


class _Payload:
    def __reduce__(self):
        return (print, ("this must never run",))


def test_weights_loader_refuses_pickled_objects_and_damaged_files(tmp_path, capsys):
    path = save_weights(tmp_path / "m.pt", {"w": torch.ones(2)}, {})
    raw = path.read_bytes()
    path.write_bytes(raw[:-9] + bytes(9))
    with pytest.raises(InputError, match="damaged or was replaced"):
        load_weights(path)
    # A file that would execute code when unpickled, with a provenance that vouches for it: still refused.
    evil = tmp_path / "evil.pt"
    torch.save({"w": _Payload()}, evil)
    import hashlib
    import json

    (tmp_path / "evil.json").write_text(
        json.dumps({"schema": "imubench.weights/1", "weights_sha256": hashlib.sha256(evil.read_bytes()).hexdigest()})
    )
    with pytest.raises(InputError, match="not a plain state_dict"):
        load_weights(evil)
    assert "must never run" not in capsys.readouterr().out
    with pytest.raises(InputError, match="provenance file .* is missing"):
        load_weights(tmp_path / "nothing.pt")
    assert pickle  # the module is imported only to make the intent explicit


def test_mismatched_weights_are_refused_with_how_to_train(tiny_weights, small):
    ergo_spec = TrialSpec(tuple(f"s{i}" for i in range(9)), small.fs, "synth-ergowear")
    est = imubench.make_estimator("lstm", weights=str(tiny_weights["lstm"]))
    with pytest.raises(InputError, match=r"imubench train lstm --dataset synth-ergowear"):
        est.reset(ergo_spec)
    other = TrialSpec(small.segments, small.fs, "cip-mtwawinda")
    with pytest.raises(InputError, match="allow_other_dataset=True"):
        est.reset(other)
    imubench.make_estimator("lstm", weights=str(tiny_weights["lstm"]), allow_other_dataset=True).reset(other)
    with pytest.raises(InputError, match="belong to estimator 'lstm'"):
        imubench.make_estimator("gru", weights=str(tiny_weights["lstm"])).reset(
            TrialSpec(small.segments, small.fs, small.name)
        )
    with pytest.raises(ImubenchError, match="no shipped weights for dataset 'cip-mtwawinda'"):
        imubench.make_estimator("lstm").reset(other)


def test_an_untrained_complementary_network_is_the_complementary_filter(small, tiny_weights):
    """With the network's correction at its identity start, comp-* blends gyro integration with TRIAD."""
    from imubench import rotations as rot

    est = imubench.make_estimator("comp-lstm", hidden=8)
    module = est.build_module(small.segments, TrainConfig()).double().eval()
    with torch.no_grad():
        module.backbone.head.weight.zero_()
    tr = small.trial(small.split("test")[0])
    inputs = {k: torch.as_tensor(np.asarray(v, dtype=np.float64))[None] for k, v in
              (("acc", tr.acc), ("gyr", tr.gyr), ("mag", tr.mag), ("dt", tr.dt()))}  # fmt: skip
    inputs["valid"] = torch.ones(1, tr.n_samples, dtype=torch.bool)
    with torch.no_grad():
        q, _ = module(inputs)
    alpha = float(torch.sigmoid(module.alpha_logit[0].detach()))  # the default 0.02, as stored (float32 logit)
    assert alpha == pytest.approx(0.02)
    expect = np.empty((tr.n_samples, tr.n_segments, 4))
    prev = rot.from_acc_mag(tr.acc[0].astype(float), tr.mag[0].astype(float))
    dt = tr.dt()
    for k in range(tr.n_samples):
        g = rot.multiply(prev, rot.from_rotvec(tr.gyr[k].astype(float) * dt[k]))
        m = rot.from_acc_mag(tr.acc[k].astype(float), tr.mag[k].astype(float))
        m = np.where(np.sum(g * m, -1, keepdims=True) < 0, -m, m)
        prev = rot.normalize((1 - alpha) * g + alpha * m)
        expect[k] = prev
    assert np.abs(q[0].numpy() - expect).max() < 1e-9


def test_the_complementary_blends_backward_is_the_exact_adjoint():
    """The hand-written backward equals numerical differentiation (gradcheck, float64) and autograd through the
    same loop, for every input, including a hemisphere flip and the state carried between steps."""
    from baselines.nn.networks import right_multiplication_matrix
    from baselines.nn.recurrence import _forward, complementary_blend
    from imubench import rotations_torch as rt

    gen = torch.Generator().manual_seed(3)
    b, t, s = 2, 6, 3
    m = right_multiplication_matrix(rt.from_rotvec(0.4 * torch.randn(b, t, s, 3, generator=gen, dtype=torch.float64)))
    glob = rt.normalize(torch.randn(b, t, s, 4, generator=gen, dtype=torch.float64))
    q0 = rt.normalize(torch.randn(b, s, 4, generator=gen, dtype=torch.float64))
    alpha = torch.tensor([[0.1], [0.3], [0.6]], dtype=torch.float64)
    args = [x.clone().requires_grad_() for x in (m, glob, q0, alpha)]
    flips = (_forward(*[a.detach() for a in args], keep=True)[1][1]).sum()
    assert 0 < int(flips) < b * t * s  # both hemispheres occur, so the sign branch is exercised
    assert torch.autograd.gradcheck(complementary_blend, args)
    weight = torch.randn(b, t, s, 4, generator=gen, dtype=torch.float64)
    ours = torch.autograd.grad((complementary_blend(*args) * weight).sum(), args)
    theirs = torch.autograd.grad((_forward(*args)[0] * weight).sum(), args)
    for a, c in zip(ours, theirs, strict=True):
        assert torch.allclose(a, c, atol=1e-12, rtol=0)


def test_retrained_weights_at_the_same_path_are_not_served_from_the_job_cache(small, tmp_path):
    first = train("gru", small, TrainConfig(epochs=1, seed=0), out_dir=tmp_path / "a", model_params={"hidden": 4},
                  log=None).weights_path  # fmt: skip
    other = train("gru", small, TrainConfig(epochs=1, seed=1), out_dir=tmp_path / "b", model_params={"hidden": 4},
                  log=None).weights_path  # fmt: skip
    path = tmp_path / "mine.pt"
    for src in (first, other):
        path.write_bytes(src.read_bytes())
        path.with_suffix(".json").write_bytes(src.with_suffix(".json").read_bytes())
        res = imubench.evaluate("gru", small, split="val", params={"weights": str(path)})
        if src == first:
            before = res.summary["qad_mean_deg"]
    assert res.summary["qad_mean_deg"] != before


# --- shipped weights --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("dataset", ["synth-ergowear", "synth-mtwawinda"])
@pytest.mark.parametrize("name", sorted(TINY))
def test_shipped_weights_exist_load_and_say_how_they_were_trained(name, dataset):
    from imubench.data.segments import SEGMENT_SETS

    est = imubench.make_estimator(name)
    path = est.weights_for(dataset)
    assert path.stat().st_size < 2_000_000
    state, prov = load_weights(path)  # hash-checked, weights_only
    assert prov["model"]["name"] == name and prov["dataset"]["name"] == dataset
    assert tuple(prov["segments"]) == SEGMENT_SETS[dataset.split("-")[1]].segments
    assert prov["dataset"]["scale"] == 1.0 and prov["dataset"]["seed"] == 0
    t = prov["training"]
    # The named recipe (the first shipped files predate recipe names: the paper's), at the shipped seed; a field
    # set for this model (e.g. tgcn's windows) differs only where the recorded command says so.
    named = recipe(t.get("recipe_name", "paper"), seed=prov["recipe"]["seed"]).to_dict()
    from imubench.training.command import OPTION_FIELDS

    words = prov["command"].split()
    for field in (f for f in named if prov["recipe"][f] != named[f]):
        value = prov["recipe"][field]
        option = OPTION_FIELDS.get(field)
        recorded = words[words.index(option) + 1] if option in words else None
        assert recorded == str(value) or f"--set {field}={value}" in prov["command"], (field, value)
    assert t["epochs_run"] == len(t["history"]) and t["complete"] == (t["epochs_run"] == prov["recipe"]["epochs"])
    assert prov["trained_on"] == [f"{dataset}:train"] and prov["command"].startswith(f"imubench train {name}")
    est.reset(TrialSpec(tuple(prov["segments"]), 60.0, dataset))  # builds the network from the provenance
