"""Skeleton pictures, animations and the env's rgb_array render (also under gymnasium's RecordVideo)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from test_results import ToyTilt

from imubench import metrics
from imubench.body import kinematics as kin
from imubench.data import Dataset
from imubench.data.segments import ERGOWEAR, MTWAWINDA
from imubench.data.toy import write_toy_dataset
from imubench.envs import TrialEnv
from imubench.harness import evaluate
from imubench.plots import plot_result
from imubench.plots.skeleton import VIEWS, TrialFrames, animate, facing, skeleton_figure


@pytest.fixture(scope="module")
def ergo(tmp_path_factory: pytest.TempPathFactory) -> Dataset:
    root = tmp_path_factory.mktemp("skel")
    path = write_toy_dataset(root / "toy-ergo.h5", name="toy-ergo", segments=ERGOWEAR.segments,
                             splits={"test": 2}, n_samples=90)  # fmt: skip
    return Dataset(path)


@pytest.fixture(scope="module")
def result(ergo: Dataset, tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    return evaluate(ToyTilt(yaw_deg=20.0), ergo, progress=False, out_dir=tmp_path_factory.mktemp("res"))


def test_skeleton_figure_draws_both_poses_where_the_kinematics_put_them(result, ergo) -> None:  # type: ignore[no-untyped-def]
    trial = ergo.split("test")[1]
    fig = skeleton_figure(result, trial=trial, time_s=0.5, dataset=ergo)
    k = 30  # 0.5 s at 60 Hz
    assert fig.get_label() == "t0.50s"
    tr = ergo.trial(trial)
    from imubench.plots import trial_estimate

    _, _, q = trial_estimate(result, trial, ergo)
    p_est, p_ref = facing(q[k], tr.quat[k].astype(np.float64), kin.ERGOWEAR_SKELETON)
    sk = kin.ERGOWEAR_SKELETON
    panels = fig.axes[:3]
    assert [ax.get_title() for ax in panels] == ["front", "side", "top"]
    qad = metrics.qad(q[k], tr.quat[k], degrees=True)
    for ax, view in zip(panels, VIEWS, strict=True):
        h, v = (np.asarray(a) for a in VIEWS[view])
        lines = ax.get_lines()
        ref_lines, est_lines = lines[: len(sk.bones)], lines[len(sk.bones) :]
        for i, b in enumerate(sk.bones):
            np.testing.assert_allclose(est_lines[i].get_xdata(), p_est[[b.start, b.end]] @ h, atol=1e-12)
            np.testing.assert_allclose(est_lines[i].get_ydata(), p_est[[b.start, b.end]] @ v, atol=1e-12)
            np.testing.assert_allclose(ref_lines[i].get_ydata(), p_ref[[b.start, b.end]] @ v, atol=1e-12)
    title = fig._suptitle.get_text()
    assert title.startswith(f"{result.name} on toy-ergo, trial {trial}")
    assert trial in title and "t = 0.50 s" in title
    assert f"{np.nanmean(qad):.1f}°" in title


def test_bone_colours_follow_the_segment_qad(ergo: Dataset) -> None:
    tr = ergo.trial(ergo.split("test")[0])
    q = tr.quat.astype(np.float64).copy()
    q[:, ERGOWEAR.index("right_forearm")] = [np.cos(0.1), np.sin(0.1), 0.0, 0.0]
    frames = TrialFrames(q, tr)
    canvas = frames.canvas(strip=False)
    frames.draw(canvas, 10)
    sk = frames.skeleton
    lines = canvas.fig.axes[0].get_lines()[len(sk.bones) :]
    for i, b in enumerate(sk.bones):
        want = canvas.cmap(canvas.norm(frames.qad[10, b.segment]))
        np.testing.assert_allclose(lines[i].get_color(), want)
    forearm = [i for i, b in enumerate(sk.bones) if b.name == "right_forearm"][0]
    assert frames.qad[10, ERGOWEAR.index("right_forearm")] > 1.0
    assert not np.allclose(lines[forearm].get_color(), canvas.cmap(0.0))
    # Only the forearm is wrong, so only the wrist and fingertips are off.
    err = kin.keypoint_errors(q[10], tr.quat[10], sk)
    assert {sk.keypoints[k] for k in np.flatnonzero(err > 1e-4)} == {"right_wrist", "right_fingertips"}
    np.testing.assert_allclose(frames.pos_cm[10], err[kin.scored_keypoints(sk)].mean(), rtol=1e-12)
    with pytest.raises(ValueError, match="outside trial"):
        frames.index(99.0)


def test_plot_skeleton_png_and_gif_animation(result, ergo, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    trial = ergo.split("test")[0]
    paths = plot_result(result, out_dir=tmp_path, trial=trial, dataset=ergo, skeleton=True, skeleton_time=1.0)
    assert paths[-1].name.endswith(f"__skeleton__{trial}__t1.00s.png")
    assert Image.open(paths[-1]).size[0] > 600
    gif = animate(result, trial=trial, out=tmp_path / "a.gif", fps=10, start=0.2, end=1.2, dataset=ergo)
    im = Image.open(gif)
    assert im.format == "GIF" and im.n_frames == 11  # 0.2 s to 1.2 s every 6 samples
    assert im.info["duration"] == 100
    frame = np.asarray(im.convert("RGB"))
    assert frame.std() > 5  # something is drawn
    with pytest.raises(ValueError, match=".gif or .mp4"):
        animate(result, trial=trial, out=tmp_path / "a.avi", dataset=ergo)


def test_mp4_animation_when_ffmpeg_is_there(result, ergo, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    from imubench.plots.skeleton import _ffmpeg

    if _ffmpeg() is None:
        pytest.skip("no ffmpeg on PATH and imageio-ffmpeg not installed")
    out = animate(result, trial=ergo.split("test")[0], out=tmp_path / "a.mp4", fps=10, end=0.9, dataset=ergo)
    assert out.read_bytes()[4:8] == b"ftyp"


def _policy(ds: Dataset, tid: str):  # type: ignore[no-untyped-def]
    q = ds.trial(tid).quat.astype(np.float64)
    tilt = np.array([np.cos(0.15), 0.0, np.sin(0.15), 0.0])
    return lambda k: q[k] * 0.5 + tilt * 0.5


def test_env_rgb_array_frames(ergo: Dataset) -> None:
    env = TrialEnv(ergo, render_mode="rgb_array")
    env.reset(seed=0, options={"trial": 0})
    blank = env.render()
    assert isinstance(blank, np.ndarray) and blank.shape == (360, 640, 3) and blank.dtype == np.uint8
    act = _policy(ergo, env.trial_ids[0])
    env.step(act(0))
    f1 = env.render()
    env.step(act(1))
    f2 = env.render()
    assert f1.shape == f2.shape == blank.shape
    assert (f1 != blank).any() and (f1 != f2).any()
    with pytest.raises(ValueError, match="render_mode"):
        TrialEnv(ergo, render_mode="human")


def test_check_env_passes_with_rgb_array_rendering(ergo: Dataset) -> None:
    from test_env import run_check_env

    run_check_env(TrialEnv(ergo, render_mode="rgb_array"))  # gymnasium's checker renders after reset and step


def test_env_rgb_array_refuses_a_dataset_without_a_kinematic_model(tmp_path: Path) -> None:
    path = write_toy_dataset(tmp_path / "one.h5", segments=("imu",), splits={"test": 1}, n_samples=20)
    with pytest.raises(kin.KinematicsError, match="no kinematic model"):
        TrialEnv(Dataset(path), render_mode="rgb_array")


def test_record_video_over_one_trial_keeps_the_score(tmp_path: Path) -> None:
    pytest.importorskip("moviepy", reason="gymnasium's RecordVideo needs moviepy (test extra)")
    import imageio_ffmpeg
    from gymnasium.wrappers import RecordVideo

    path = write_toy_dataset(tmp_path / "mtw.h5", name="toy-mtw", segments=MTWAWINDA.segments,
                             splits={"test": 1}, n_samples=24)  # fmt: skip
    ds = Dataset(path)

    def run(env):  # type: ignore[no-untyped-def]
        env.reset(seed=0, options={"trial": 0})
        act = _policy(ds, ds.split("test")[0])
        k, truncated, info = 0, False, {}
        while not truncated:
            _, _, _, truncated, info = env.step(act(k))
            k += 1
        frames = list(getattr(env, "recorded_frames", []))  # RecordVideo writes them out on close
        env.close()
        return info["summary"], frames

    plain, _ = run(TrialEnv(ds))
    video_dir = tmp_path / "video"
    recorded, frames = run(RecordVideo(TrialEnv(ds, render_mode="rgb_array"), str(video_dir),
                                       episode_trigger=lambda e: True, name_prefix="trial"))  # fmt: skip
    assert recorded == plain  # rendering changes nothing about the score
    assert len(frames) == 25  # the reset frame and one per step
    assert all(f.shape == (360, 640, 3) and f.dtype == np.uint8 for f in frames)
    assert all((a != b).any() for a, b in zip(frames[1:], frames[2:], strict=False))  # every step draws anew
    videos = sorted(video_dir.glob("*.mp4"))
    assert len(videos) == 1
    reader = imageio_ffmpeg.read_frames(str(videos[0]))
    assert tuple(next(reader)["size"]) == (640, 360)
    assert len(list(reader)) >= 24  # the encoder may round the last frame of 25/60 s away


def test_cli_plot_skeleton_and_animate(result, ergo, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    from typer.testing import CliRunner

    from imubench.cli import app

    runner = CliRunner()
    trial = ergo.split("test")[0]
    res = runner.invoke(app, ["plot", result.files["result"], "--skeleton", "--trial", trial, "--time", "0.5",
                              "-o", str(tmp_path)])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert res.stdout.strip().splitlines()[-1].endswith(f"__skeleton__{trial}__t0.50s.png")
    res = runner.invoke(app, ["plot", result.files["result"], "--time", "0.5"])
    assert res.exit_code != 0
    res = runner.invoke(app, ["animate", result.files["result"], "--trial", trial, "--end", "0.5", "--fps", "6",
                              "--out", str(tmp_path / "x.gif")])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert Image.open(tmp_path / "x.gif").n_frames == 4  # 0 to 0.5 s every 10 samples


def test_cli_kinematics_floor_json() -> None:
    import json

    from helpers_env import synth_small
    from typer.testing import CliRunner

    from imubench.cli import app

    synth_small("synth-ergowear")
    res = CliRunner().invoke(app, ["kinematics-floor", "synth-ergowear", "--scale", "small", "--format", "json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["summary"]["dataset"] == "synth-ergowear" and out["summary"]["pos_mean_cm"] > 0
    assert [r["keypoint"] for r in out["per_keypoint"]] == list(kin.ERGOWEAR_SKELETON.keypoints[1:])


def test_evaluate_results_carry_position_errors(result) -> None:  # type: ignore[no-untyped-def]
    """evaluate scores positions through the one scorer; the result file keeps them."""
    from imubench.results import Result

    s = result.summary
    assert s["pos_mean_cm"] > 0 and s["pos_p95_cm"] >= s["pos_median_cm"] > 0
    assert [r["keypoint"] for r in result.per_keypoint] == list(kin.ERGOWEAR_SKELETON.keypoints[1:])
    assert all("pos_mean_cm" in r for r in result.per_trial)
    loaded = Result.load(result.files["result"])
    assert loaded.per_keypoint == result.per_keypoint and loaded.summary["pos_mean_cm"] == s["pos_mean_cm"]
    from imubench.results import format_result

    assert "position error" in format_result(loaded) and "right_fingertips" in format_result(loaded)


def test_leaderboard_shows_the_position_column(result, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    from imubench import leaderboard as lb

    lb.write_entry(result, directory=tmp_path / "lb")
    rows = lb.load_rows(tmp_path / "lb")
    assert rows[0].pos_mean_cm == result.summary["pos_mean_cm"]
    md = lb.render(rows, "md")
    assert "position (cm)" in md and f"{result.summary['pos_mean_cm']:.2f}" in md
    assert "pos_mean_cm" in lb.render(rows, "csv").splitlines()[0]


def test_an_animation_keeps_its_frame_rate_and_its_frame_budget(result, ergo, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    from PIL import Image

    from imubench.plots.skeleton import gif_durations

    # 66.7 ms frames: GIF centiseconds alternate so the running time never drifts (all-60 ms plays 11 % fast).
    durations = gif_durations(30, 4 / 60)
    assert set(durations) == {60, 70} and abs(sum(durations) - 30 * 4000 / 60) <= 5
    trial = ergo.split("test")[0]
    gif = animate(result, trial=trial, out=tmp_path / "b.gif", fps=15, dataset=ergo, max_frames=5)
    assert "animating 5 frames" in capsys.readouterr().err
    with Image.open(gif) as im:
        assert im.n_frames == 5
        total = 0
        for k in range(im.n_frames):
            im.seek(k)
            total += im.info["duration"]
    assert abs(total - 5 * 4000 / 60) <= 10
