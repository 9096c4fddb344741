"""Forward kinematics (numpy and torch): layout, bone lengths, which keypoints a segment moves, the metric.

Quaternions are ``(w, x, y, z)`` rotating segment → NWU world (identity in the T-pose); positions in m.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from imubench import rotations as R
from imubench.body import kinematics as K
from imubench.body import kinematics_torch as KT
from imubench.data.segments import ERGOWEAR, MTWAWINDA

RNG = np.random.default_rng(5)
SKELETONS = [K.ERGOWEAR_SKELETON, K.MTWAWINDA_SKELETON]


def tpose(sk: K.Skeleton, t: int = 1) -> np.ndarray:
    return R.identity((t, len(sk.segments)))


def random_quats(shape: tuple[int, ...]) -> np.ndarray:
    q = RNG.normal(size=(*shape, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def rx(deg: float) -> np.ndarray:
    return R.from_axis_angle([1.0, 0.0, 0.0], math.radians(deg))


def test_tpose_layout_mtwawinda_exact() -> None:
    sk = K.MTWAWINDA_SKELETON
    p = K.forward_kinematics(tpose(sk), sk)[0]
    at = {name: p[i] for i, name in enumerate(sk.keypoints)}
    s10, c10 = math.sin(math.radians(10)), math.cos(math.radians(10))
    expected = {
        "pelvis": (0, 0, 0), "t12": (0, 0, 0.30), "neck": (0, 0, 0.55), "head_top": (0, 0, 0.65),
        "right_clavicle": (0, -0.05 * c10, 0.55 - 0.05 * s10), "left_clavicle": (0, 0.05 * c10, 0.55 - 0.05 * s10),
        "right_shoulder": (0, -0.05 * c10 - 0.10, 0.55 - 0.05 * s10),
        "right_elbow": (0, -0.05 * c10 - 0.45, 0.55 - 0.05 * s10),
        "right_wrist": (0, -0.05 * c10 - 0.70, 0.55 - 0.05 * s10),
        "right_fingertips": (0, -0.05 * c10 - 0.80, 0.55 - 0.05 * s10),
        "left_fingertips": (0, 0.05 * c10 + 0.80, 0.55 - 0.05 * s10),
        "right_hip": (0, -0.10, 0), "right_knee": (0, -0.10, -0.45), "right_ankle": (0, -0.10, -0.88),
        "right_toes": (0.10, -0.10, -0.88), "left_toes": (0.10, 0.10, -0.88),
    }  # fmt: skip
    for name, xyz in expected.items():
        np.testing.assert_allclose(at[name], xyz, atol=1e-15, err_msg=name)
    # Mirror symmetry: every left keypoint is its right twin with y negated.
    for name in sk.keypoints:
        if name.startswith("left_"):
            np.testing.assert_allclose(at[name], at["right_" + name[5:]] * [1, -1, 1], atol=1e-15)


def test_npose_layout_ergowear_arms_hang() -> None:
    """N-pose: arms rotated 90° about x (right +, left −) hang straight down from the shoulders."""
    sk = K.ERGOWEAR_SKELETON
    q = tpose(sk)[0]
    for name, sign in (("right", 1.0), ("left", -1.0)):
        for seg in ("upper_arm", "forearm", "hand"):
            q[ERGOWEAR.index(f"{name}_{seg}")] = rx(sign * 90.0)
    p = K.forward_kinematics(q, sk)
    k = sk.keypoint
    shoulder_z = 0.55 - 0.15 * math.sin(math.radians(10))
    for side, y in (("right", -1), ("left", 1)):
        np.testing.assert_allclose(p[k(f"{side}_shoulder")], (0, y * 0.15 * math.cos(math.radians(10)), shoulder_z),
                                   atol=1e-15)  # fmt: skip
        for joint, drop in (("elbow", 0.35), ("wrist", 0.60), ("fingertips", 0.70)):
            np.testing.assert_allclose(p[k(f"{side}_{joint}")] - p[k(f"{side}_shoulder")], (0, 0, -drop), atol=1e-14)


def test_scapula_and_hip_directions_follow_the_published_euler_angles() -> None:
    """§6: MTw scapulae = stern ⊗ XYZ [0, −π/2, ∓π/1.8] and hips = pelvis ⊗ XYZ [0, 0, ∓π/2] turn the x axis."""
    sk = K.MTWAWINDA_SKELETON
    by_name = {b.name: b for b in sk.bones}
    x = np.array([1.0, 0.0, 0.0])
    for side, sign in (("right", -1.0), ("left", 1.0)):
        scap = R.rotate(R.from_euler_xyz([0.0, -math.pi / 2, sign * math.pi / 1.8]), x)
        np.testing.assert_allclose(by_name[f"{side}_scapula"].direction, scap, atol=1e-15)
        hip = R.rotate(R.from_euler_xyz([0.0, 0.0, sign * math.pi / 2]), x)
        np.testing.assert_allclose(by_name[f"{side}_hip"].direction, hip, atol=1e-15)


@pytest.mark.parametrize("sk", SKELETONS, ids=lambda s: s.name)
def test_bone_lengths_are_the_defaults_in_any_pose(sk: K.Skeleton) -> None:
    q = random_quats((50, len(sk.segments)))
    p = K.forward_kinematics(q, sk)
    seg_len = dict(zip(*((ERGOWEAR.segments, ERGOWEAR.lengths) if sk.name == "ergowear"
                         else (MTWAWINDA.segments, MTWAWINDA.lengths)), strict=True))  # fmt: skip
    for b in sk.bones:
        got = np.linalg.norm(p[:, b.end] - p[:, b.start], axis=-1)
        want = K.DUMMY_LENGTHS[sk.name][b.name.split("_", 1)[1]] if b.dummy else seg_len[b.name]
        np.testing.assert_allclose(got, want, atol=1e-14, err_msg=b.name)
    # Every real segment drives exactly one bone of its own name; keypoints are all distinct names.
    assert sorted(b.name for b in sk.bones if not b.dummy) == sorted(sk.segments)
    assert len(set(sk.keypoints)) == sk.n_keypoints == len(sk.bones) + 1


def _descendants(parents: tuple[int, ...], s: int) -> set[int]:
    out = {s}
    for i, p in enumerate(parents):
        if p in out:
            out.add(i)
    return out


@pytest.mark.parametrize("sk", SKELETONS, ids=lambda s: s.name)
def test_rotating_one_segment_moves_exactly_its_descendants(sk: K.Skeleton) -> None:
    segset = ERGOWEAR if sk.name == "ergowear" else MTWAWINDA
    base = random_quats((len(sk.segments),))
    p0 = K.forward_kinematics(base, sk)
    for s in range(len(sk.segments)):
        q = base.copy()
        q[s] = R.multiply(R.from_axis_angle(RNG.normal(size=3), 0.7), q[s])
        p1 = K.forward_kinematics(q, sk)
        moved = {k for k in range(sk.n_keypoints) if np.linalg.norm(p1[k] - p0[k]) > 1e-12}
        desc = _descendants(segset.parents, s)  # from the segment tree of data/segments.py
        expected = {b.end for b in sk.bones if b.segment in desc}
        assert moved == expected, (sk.segments[s], sorted(sk.keypoints[k] for k in moved ^ expected))
        # Global-segment FK: only the rotated segment's bones turn; everything beyond them is carried along,
        # so each keypoint shifts by the change of the rotated segment's bone vectors on its path.
        local = sk.local_bones()
        delta = {i: R.rotate(q[s], local[i]) - R.rotate(base[s], local[i]) for i, b in enumerate(sk.bones)
                 if b.segment == s}  # fmt: skip
        end_bone = {b.end: i for i, b in enumerate(sk.bones)}
        for k in range(sk.n_keypoints):
            shift, j = np.zeros(3), k
            while j != sk.root:
                i = end_bone[j]
                shift += delta.get(i, 0.0)
                j = sk.bones[i].start
            np.testing.assert_allclose(p1[k] - p0[k], shift, atol=1e-12)


def test_known_examples_of_what_a_segment_moves() -> None:
    sk = K.MTWAWINDA_SKELETON
    kp = sk.keypoints
    by_seg = {s: {kp[b.end] for b in sk.bones if b.segment in _descendants(MTWAWINDA.parents, i)}
              for i, s in enumerate(sk.segments)}  # fmt: skip
    assert by_seg["right_forearm"] == {"right_wrist", "right_fingertips"}
    assert by_seg["right_lower_leg"] == {"right_ankle", "right_toes"}
    assert by_seg["head"] == {"head_top"}
    assert by_seg["pelvis"] == set(kp) - {"pelvis"}  # the hips ride on the pelvis
    assert {kp[k] for k in range(sk.n_keypoints) if 2 in sk.keypoint_segments[k]} == {"head_top"}


def test_lengths_scale_and_root_position() -> None:
    sk = K.ERGOWEAR_SKELETON
    q = random_quats((7, len(sk.segments)))
    p = K.forward_kinematics(q, sk)
    np.testing.assert_allclose(K.forward_kinematics(q, sk, scale=1.2), 1.2 * p, atol=1e-14)
    root = RNG.normal(size=(7, 3))
    np.testing.assert_allclose(K.forward_kinematics(q, sk, root_position=root), p + root[:, None], atol=1e-14)
    longer = K.forward_kinematics(q, sk, lengths={"right_forearm": 0.30})
    k = sk.keypoint("right_wrist")
    np.testing.assert_allclose(np.linalg.norm(longer[:, k] - longer[:, sk.keypoint("right_elbow")], axis=-1), 0.30)
    np.testing.assert_allclose(longer[:, sk.keypoint("left_wrist")], p[:, sk.keypoint("left_wrist")])


def array_forward_kinematics(q: np.ndarray, sk: K.Skeleton, lengths=None, scale=1.0, root=None) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The array formulation the compiled walk evaluates per sample: rotate every bone, then walk from the root."""
    qb = q[..., sk.bone_segments, :]
    vec = R.rotate(qb / np.linalg.norm(qb, axis=-1, keepdims=True), sk.local_bones(lengths, scale))
    pos = np.empty((*q.shape[:-2], sk.n_keypoints, 3))
    pos[..., sk.root, :] = np.zeros(3) if root is None else root
    for i, b in enumerate(sk.bones):
        pos[..., b.end, :] = pos[..., b.start, :] + vec[..., i, :]
    return pos


@pytest.mark.parametrize("sk", SKELETONS, ids=lambda s: s.name)
def test_compiled_kinematics_equal_the_array_formulas_bit_for_bit(sk: K.Skeleton) -> None:
    s = len(sk.segments)
    q = RNG.normal(size=(2, 30, s, 4)) * RNG.uniform(0.5, 2.0, size=(2, 30, s, 1))
    q[0, 3, 1] = np.nan
    q[1, 4, 2, 0] = np.nan
    q2 = RNG.normal(size=q.shape)
    root = RNG.normal(size=(2, 30, 3))
    np.testing.assert_array_equal(K.forward_kinematics(q, sk), array_forward_kinematics(q, sk))
    lengths = {sk.bone_names[-1]: 0.31}
    np.testing.assert_array_equal(K.forward_kinematics(q, sk, lengths, 1.3, root),
                                  array_forward_kinematics(q, sk, lengths, 1.3, root))  # fmt: skip
    np.testing.assert_array_equal(K.forward_kinematics(q[0, 0], sk, root_position=root[0, 0]),
                                  array_forward_kinematics(q[0, 0], sk, root=root[0, 0]))  # fmt: skip
    np.testing.assert_array_equal(K.forward_kinematics(q[:, :, None].swapaxes(2, 3)[:, :, :, 0], sk),
                                  array_forward_kinematics(q, sk))  # a non-contiguous input  # fmt: skip
    assert K.forward_kinematics(q[:0], sk).shape == (0, 30, sk.n_keypoints, 3)
    want = K.CM * np.linalg.norm(array_forward_kinematics(q, sk) - array_forward_kinematics(q2, sk), axis=-1)
    np.testing.assert_array_equal(K.keypoint_errors(q, q2, sk), want)
    ref = K.forward_kinematics(q2, sk)
    ref.flags.writeable = False  # the scorer's cached reference keypoints are read-only
    np.testing.assert_array_equal(K.keypoint_errors(q, None, sk, ref_positions=ref), want)
    static = K.CM * np.linalg.norm(array_forward_kinematics(q, sk) - array_forward_kinematics(q2[0, 0], sk), axis=-1)
    np.testing.assert_array_equal(K.keypoint_errors(q, q2[0, 0], sk), static)  # one reference pose, broadcast


def test_bad_input_errors_name_what_was_expected() -> None:
    sk = K.ERGOWEAR_SKELETON
    with pytest.raises(K.KinematicsError, match=r"\(\.\.\., 9, 4\)"):
        K.forward_kinematics(np.zeros((3, 17, 4)), sk)
    with pytest.raises(K.KinematicsError, match="unknown bone"):
        sk.lengths({"tail": 0.2})
    with pytest.raises(K.KinematicsError, match="non-negative"):
        sk.lengths({"t8": -0.2})
    with pytest.raises(K.KinematicsError, match="no kinematic model"):
        K.skeleton_for(("imu",))
    assert K.skeleton_for("synth-mtwawinda") is K.MTWAWINDA_SKELETON
    assert K.skeleton_for(MTWAWINDA.segments) is K.MTWAWINDA_SKELETON


def test_nan_reference_only_blanks_the_keypoints_it_moves() -> None:
    sk = K.MTWAWINDA_SKELETON
    q = random_quats((4, len(sk.segments)))
    q[2, MTWAWINDA.index("left_lower_leg")] = np.nan
    p = K.forward_kinematics(q, sk)
    bad = {sk.keypoints[k] for k in range(sk.n_keypoints) if np.isnan(p[2, k]).any()}
    assert bad == {"left_ankle", "left_toes"}
    assert np.isfinite(p[[0, 1, 3]]).all()


@pytest.mark.parametrize("sk", SKELETONS, ids=lambda s: s.name)
def test_torch_twin_equals_numpy(sk: K.Skeleton) -> None:
    q = random_quats((3, 20, len(sk.segments))) * RNG.uniform(0.5, 2.0, size=(3, 20, len(sk.segments), 1))
    root = RNG.normal(size=(3, 20, 3))
    want = K.forward_kinematics(q, sk, scale=1.1, root_position=root)
    got = KT.forward_kinematics(torch.as_tensor(q), sk, scale=1.1, root_position=torch.as_tensor(root))
    assert got.dtype == torch.float64 and tuple(got.shape) == want.shape
    np.testing.assert_allclose(got.numpy(), want, atol=1e-12)
    q2 = random_quats(q.shape[:-1])
    e_np = K.keypoint_errors(q, q2, sk)
    e_t = KT.keypoint_errors(torch.as_tensor(q), torch.as_tensor(q2), sk)
    np.testing.assert_allclose(e_t.numpy(), e_np, atol=1e-9)
    # float32 and autograd: finite gradients, also at zero error.
    qt = torch.as_tensor(q, dtype=torch.float32).requires_grad_(True)
    loss = KT.keypoint_errors(qt, torch.as_tensor(q, dtype=torch.float32), sk).mean()
    loss.backward()
    assert float(loss.detach()) < 1e-4 and qt.grad is not None and torch.isfinite(qt.grad).all()


def test_metric_is_zero_for_the_reference_and_hand_computed_for_one_bent_elbow() -> None:
    sk = K.ERGOWEAR_SKELETON
    ref = tpose(sk, 3)
    assert np.all(K.keypoint_errors(ref, ref, sk) == 0.0)
    est = ref.copy()
    # Right forearm turned 90° about z: it points forward (+x) instead of right (−y); the hand stays.
    est[:, ERGOWEAR.index("right_forearm")] = R.from_axis_angle([0.0, 0.0, 1.0], math.pi / 2)
    err = K.keypoint_errors(est, ref, sk)
    moved = 100.0 * 0.25 * math.sqrt(2.0)  # the wrist goes from (0, −.25, 0) to (.25, 0, 0) off the elbow
    expected = np.zeros(sk.n_keypoints)
    expected[[sk.keypoint("right_wrist"), sk.keypoint("right_fingertips")]] = moved
    np.testing.assert_allclose(err, np.broadcast_to(expected, err.shape), atol=1e-12)
    assert K.scored_keypoints(sk) == list(range(1, 12))


def test_heading_frame_turns_the_body_to_face_north() -> None:
    sk = K.MTWAWINDA_SKELETON
    yaw = R.from_axis_angle([0.0, 0.0, 1.0], 2.0)
    q = R.multiply(yaw, random_quats((len(sk.segments),)))
    q[0] = R.multiply(yaw, R.from_axis_angle([0.0, 1.0, 0.0], 0.3))  # pelvis pitched, then turned
    h = K.heading_frame(q, sk)
    np.testing.assert_allclose(R.canonical(h), R.canonical(yaw), atol=1e-12)


@pytest.mark.parametrize("name", ["synth-ergowear", "synth-mtwawinda"])
def test_true_keypoints_and_the_model_floor_against_the_simulator(name: str) -> None:
    """The simulator's stored origins are keypoints 0..S-1; its distal ends sit one (scaled) bone beyond."""
    from helpers_env import synth_small

    from imubench.body.floor import model_floor, true_keypoints
    from imubench.data.synth.body import REFERENCE_HEIGHT
    from imubench.data.synth.population import subject_height

    ds = synth_small(name)
    sk = K.skeleton_for(ds.segments)
    tr = ds.trial(ds.split("test")[0])
    truth = true_keypoints(tr, ds.seed)
    np.testing.assert_array_equal(truth[:, : len(sk.segments)], tr.pos)
    scale = subject_height(sk.name, tr.subject, ds.seed) / REFERENCE_HEIGHT
    head_top = sk.keypoint("head_top")
    np.testing.assert_allclose(np.linalg.norm(truth[:, head_top] - truth[:, sk.keypoint("neck")], axis=-1),
                               0.10 * scale, rtol=1e-5)  # fmt: skip
    # The simulator's trunk is the model's trunk scaled to the subject: t12 sits exactly 0.30 m·scale up the pelvis.
    np.testing.assert_allclose(np.linalg.norm(tr.pos[:, 1] - tr.pos[:, 0], axis=-1), 0.30 * scale, rtol=1e-5)
    default = model_floor(ds, "test")["summary"]
    scaled = model_floor(ds, "test", subject_lengths=True)
    assert scaled["summary"]["pos_mean_cm"] < default["pos_mean_cm"]
    rows = {r["keypoint"]: r for r in scaled["per_keypoint"]}
    if name == "synth-ergowear":
        # Same geometry as the model (scapula 10° down): with the subject's lengths only float32 rounding
        # of the stored data and the 0.148/0.026 m rounding of the simulator's shoulder are left.
        assert scaled["summary"]["pos_mean_cm"] < 0.1
    else:
        # The MTw simulator's feet point 0.04 m down and its shoulders sit lower than the model's: the
        # toes and arms keep an error even with the subject's lengths, the spine and legs do not.
        assert rows["right_knee"]["pos_mean_cm"] < 0.01 and rows["neck"]["pos_mean_cm"] < 0.01
        assert rows["right_toes"]["pos_mean_cm"] > 1.0 and rows["right_wrist"]["pos_mean_cm"] > 1.0


def _tpose_dataset(path, lengths: dict[str, int], pose=None):  # type: ignore[no-untyped-def]
    """A dataset whose reference is the T-pose throughout (only ``quat`` matters for scoring), or ``pose`` (S, 4)."""
    from imubench.data import Dataset, DatasetMeta, DatasetWriter, Trial

    segs = ERGOWEAR.segments
    trials = []
    for tid, t in lengths.items():
        z = np.zeros((t, len(segs), 3), np.float32)
        up = z.copy()
        up[..., 2] = 1.0
        ident = R.identity((t, len(segs))).astype(np.float32)
        if pose is not None:
            ident = np.broadcast_to(np.asarray(pose, np.float32), ident.shape).copy()
        trials.append(Trial(id=tid, subject=tid.split("_")[0], sequence="still", repetition="1", fs=60.0,
                            segments=segs, acc=up, gyr=z, mag=up, quat=ident))  # fmt: skip
    meta = DatasetMeta(name="tpose", version="1", fs=60.0, segments=segs, splits={"test": list(lengths)},
                       provenance={"seed": 0, "scale": 1.0})  # fmt: skip
    with DatasetWriter(path, meta) as wr:
        for tr in trials:
            wr.add(tr)
    return Dataset(path)


def test_scorer_position_error_is_zero_for_the_reference_and_hand_computed_for_a_bent_elbow(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from imubench.scoring import score_predictions

    ds = _tpose_dataset(tmp_path / "tpose.h5", {"s00_a": 5, "s01_b": 15})
    exact = {tid: ds.trial(tid).quat for tid in ds.split("test")}
    zero = score_predictions(exact, ds, "test")
    assert zero["summary"]["pos_mean_cm"] == 0.0 and zero["summary"]["pos_p95_cm"] == 0.0
    assert [r["keypoint"] for r in zero["per_keypoint"]] == list(K.ERGOWEAR_SKELETON.keypoints[1:])
    bent = dict(exact)
    q = exact["s00_a"].astype(np.float64).copy()
    q[:, ERGOWEAR.index("right_forearm")] = R.from_axis_angle([0.0, 0.0, 1.0], math.pi / 2)  # forearm forward
    bent["s00_a"] = q
    res = score_predictions(bent, ds, "test")
    moved = 100.0 * 0.25 * math.sqrt(2.0)  # wrist and fingertips, the 2 of 11 non-root keypoints that move
    rows = {r["keypoint"]: r for r in res["per_keypoint"]}
    assert rows["right_wrist"]["pos_mean_cm"] == pytest.approx(moved * 5 / 20, abs=1e-4)  # float32 storage
    assert rows["right_elbow"]["pos_mean_cm"] == 0.0 and rows["left_fingertips"]["pos_mean_cm"] == 0.0
    trials = {r["trial"]: r for r in res["per_trial"]}
    assert trials["s00_a"]["pos_mean_cm"] == pytest.approx(2 * moved / 11, abs=1e-4)
    assert trials["s01_b"]["pos_mean_cm"] == 0.0
    assert res["summary"]["pos_mean_cm"] == pytest.approx(2 * moved / 11 * 5 / 20, abs=1e-4)
    assert res["summary"]["pos_p95_cm"] == 0.0  # 10 of 220 values are off: below the 95th percentile


def test_the_scorers_reference_cache_never_outlives_the_file_it_was_read_from(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Scoring keeps each reference trial (and its keypoints) for the next estimator, keyed by the file's content
    hash: a dataset rewritten at the same path with another reference is scored against the new one."""
    from imubench.scoring import score_predictions

    path = tmp_path / "tpose.h5"
    ds = _tpose_dataset(path, {"s00_a": 5})
    tpose = {"s00_a": ds.trial("s00_a").quat}
    assert score_predictions(tpose, ds, "test")["summary"]["qad_mean_deg"] == 0.0
    path.unlink()
    pose = np.tile(R.identity(()), (len(ERGOWEAR.segments), 1))
    pose[ERGOWEAR.index("right_forearm")] = R.from_axis_angle([0.0, 0.0, 1.0], math.pi / 2)
    rewritten = _tpose_dataset(path, {"s00_a": 5}, pose)
    assert rewritten.sha256 != ds.sha256
    res = score_predictions(tpose, rewritten, "test")
    assert res["summary"]["qad_mean_deg"] == pytest.approx(90.0 / len(ERGOWEAR.segments), abs=1e-3)
    assert res["summary"]["pos_mean_cm"] > 0.0


def test_scorer_has_no_position_error_without_a_kinematic_model(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from imubench.data import Dataset
    from imubench.data.toy import write_toy_dataset
    from imubench.scoring import score_predictions

    ds = Dataset(write_toy_dataset(tmp_path / "one.h5", segments=("imu",), splits={"test": 1}, n_samples=20))
    res = score_predictions({t: ds.trial(t).quat for t in ds.split("test")}, ds, "test")
    assert res["per_keypoint"] == [] and "pos_mean_cm" not in res["summary"]
    assert "pos_mean_cm" not in res["per_trial"][0]


def test_shared_trials_are_read_once_read_only_and_never_served_for_other_content(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """The harness's workers and the scorer read trials through Dataset.shared_trial: one read per process, arrays
    that cannot be written into, a new read when the file's content changes, and no sharing for subclasses."""
    from imubench.data import Dataset

    path = tmp_path / "tpose.h5"
    ds = _tpose_dataset(path, {"s00_a": 5})
    first = ds.shared_trial("s00_a")
    assert Dataset(path).shared_trial("s00_a") is first  # another Dataset object of the same file and content
    with pytest.raises(ValueError, match="read-only"):
        first.quat[0, 0, 0] = 2.0
    assert ds.trial("s00_a").quat.flags.writeable  # the plain read is the caller's own copy
    path.unlink()
    pose = np.tile(R.identity(()), (len(ERGOWEAR.segments), 1))
    pose[0] = R.from_axis_angle([0.0, 0.0, 1.0], 1.0)
    again = _tpose_dataset(path, {"s00_a": 5}, pose).shared_trial("s00_a")
    assert again is not first and np.allclose(again.quat[0, 0], R.from_axis_angle([0.0, 0.0, 1.0], 1.0), atol=1e-6)

    class Renamed(Dataset):
        pass

    assert Renamed(path).shared_trial("s00_a") is not Renamed(path).shared_trial("s00_a")
