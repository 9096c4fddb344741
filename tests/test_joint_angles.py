"""The joint-angle metric: relative orientations parent⁻¹ ⊗ child, in the one scorer, on the board."""

from __future__ import annotations

import numpy as np
import pytest

from imubench import rotations as rot
from imubench.data.segments import SEGMENT_SETS
from imubench.scoring import joint_errors, joints_of


def _random_body(t: int, s: int, seed: int = 0) -> np.ndarray:
    q = np.random.default_rng(seed).normal(size=(t, s, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


@pytest.mark.parametrize("name", ["ergowear", "mtwawinda"])
def test_a_rotation_shared_by_every_segment_does_not_change_joint_angles(name: str) -> None:
    segments = SEGMENT_SETS[name].segments
    joints = joints_of(tuple(segments))
    assert len(joints) == len(segments) - 1  # a tree: one joint per non-root segment
    ref = _random_body(40, len(segments))
    common = rot.from_axis_angle(np.array([0.3, -0.2, 0.93]) / np.linalg.norm([0.3, -0.2, 0.93]), 1.1)
    est = rot.multiply(common, ref)  # one heading/tilt offset of the whole body
    assert np.abs(joint_errors(est, ref, joints)).max() < 1e-9
    from imubench import metrics

    assert metrics.qad(est, ref, degrees=True).min() > 10  # while the world QAD sees it everywhere


def test_a_segment_local_error_shows_only_in_the_joints_that_touch_it() -> None:
    segments = SEGMENT_SETS["mtwawinda"].segments
    joints = joints_of(tuple(segments))
    ref = _random_body(30, len(segments), seed=1)
    est = ref.copy()
    k = 4
    est[:, k] = rot.multiply(est[:, k], rot.from_axis_angle(np.array([1.0, 0.0, 0.0]), np.radians(7.0)))
    err = joint_errors(est, ref, joints)
    touched = [j for j, (p, c) in enumerate(joints) if k in (p, c)]
    assert touched and np.allclose(err[:, touched], 7.0, atol=1e-6)
    assert np.abs(np.delete(err, touched, axis=1)).max() < 1e-9


def test_results_carry_joint_scores_and_the_board_a_joint_section(tmp_path) -> None:  # noqa: ANN001
    import imubench
    from imubench import leaderboard as lb
    from imubench.leaderboard.render import render
    from imubench.leaderboard.rows import load_rows

    small = imubench.load_dataset("synth-mtwawinda", scale="small")
    res = imubench.evaluate("madgwick-marg", small, progress=False, out_dir=tmp_path / "r", jobs=1)
    s = res.summary
    assert s["joint_qad_mean_deg"] > 0 and len(res.per_joint) == 16
    assert {"parent", "child", "qad_mean_deg"} <= set(res.per_joint[0])
    assert all("joint_qad_mean_deg" in t for t in res.per_trial)
    n = np.array([j["n"] for j in res.per_joint], float)
    pooled = float((np.array([j["qad_mean_deg"] for j in res.per_joint]) * n).sum() / n.sum())
    assert pooled == pytest.approx(s["joint_qad_mean_deg"], rel=1e-9)  # pooled over samples and joints
    lb.write_entry(res, directory=tmp_path / "lb")
    (row,) = load_rows(tmp_path / "lb", reference=False)
    page = render([row], "md")
    assert row.joint_qad_mean_deg == pytest.approx(s["joint_qad_mean_deg"]) and "## Joint angles" in page
