"""The one declared place where the suite names baselines: the paper's tables and the benchmark's pairs.

The core never hard-codes an estimator name elsewhere; ``reproduce`` and ``bench`` read these. Facts from
the Deep Inertial Pose paper (Table ``tab:table_classicalfilter_results``): QAD in degrees (mean ± std
pooled over every sample and segment of the test split) and inference time (ms per full-body sample) on
the real Ergowear and MTw Awinda data. A learned or new baseline joins a table by adding a row here.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PaperRow:
    """One cell pair of the paper's table: QAD mean and std (degrees), inference time mean and std (ms)."""

    qad_mean: float
    qad_std: float
    time_ms: float
    time_ms_std: float


#: Our synthetic dataset for each of the paper's datasets.
DATASET_FOR = {"ergowear": "synth-ergowear", "mtwawinda": "synth-mtwawinda"}
#: The datasets ``run-baselines`` and the studies cover by default: the simulated twins of the paper's two datasets.
DEFAULT_DATASETS = tuple(DATASET_FOR.values())

#: The paper's classical-filter rows in its order: (label, our estimator).
PAPER_ESTIMATORS: tuple[tuple[str, str], ...] = (
    # ahrs 0.3's Mahony, the one the paper ran: its integral term is not accumulated (ahrs issue #36).
    ("Mahony (w/o mag)", "mahony-imu-ahrs03"),
    ("Madgwick (w/o mag)", "madgwick-imu"),
    ("Madgwick (w/ mag)", "madgwick-marg"),
    ("Madgwick (w/ mag reject)", "madgwick-marg-reject"),
    ("EKF (w/ mag)", "ekf-marg"),
    ("Integral", "integral"),
)

#: The paper's table as data: ``PAPER_CLASSICAL[family][estimator]`` (family "ergowear" or "mtwawinda").
PAPER_CLASSICAL: dict[str, dict[str, PaperRow]] = {
    "ergowear": {
        "mahony-imu-ahrs03": PaperRow(20.73, 19.39, 0.38, 0.01),
        "madgwick-imu": PaperRow(20.71, 20.34, 0.35, 0.01),
        "madgwick-marg": PaperRow(23.23, 17.58, 1.15, 0.03),
        "madgwick-marg-reject": PaperRow(22.86, 17.50, 1.15, 0.02),
        "ekf-marg": PaperRow(27.48, 20.56, 1.09, 0.02),
        "integral": PaperRow(26.74, 27.77, 0.18, 0.00),
    },
    "mtwawinda": {
        "mahony-imu-ahrs03": PaperRow(12.35, 14.00, 0.38, 0.01),
        "madgwick-imu": PaperRow(11.24, 13.25, 0.36, 0.01),
        "madgwick-marg": PaperRow(7.87, 6.76, 1.16, 0.02),
        "madgwick-marg-reject": PaperRow(7.76, 6.75, 1.17, 0.01),
        "ekf-marg": PaperRow(10.17, 7.11, 1.12, 0.01),
        "integral": PaperRow(17.03, 17.79, 0.19, 0.00),
    },
}

#: The paper's findings are stated about these groups of its filters.
MAGNETOMETER_FILTERS = frozenset({"madgwick-marg", "madgwick-marg-reject", "ekf-marg"})
NO_MAGNETOMETER_FILTERS = frozenset({"mahony-imu-ahrs03", "madgwick-imu"})
MADGWICK_WITH_MAG = frozenset({"madgwick-marg", "madgwick-marg-reject"})
MADGWICK_NO_MAG = "madgwick-imu"
MADGWICK_REJECT = "madgwick-marg-reject"
INTEGRAL = "integral"
MAHONY_AHRS03 = "mahony-imu-ahrs03"

#: Printed under the table: which Mahony the paper's row is.
MAHONY_NOTE = (
    "Mahony (w/o mag) is `mahony-imu-ahrs03`: the Mahony of ahrs 0.3.x, which the paper's pipeline "
    "installed, adds k_I·e of the current sample instead of the accumulated integral (ahrs issue #36). "
    "Mahony's filter with its integral term is `mahony-imu` (see docs/calibration.md)."
)

#: The baselines the speed benchmark (``imubench bench``) times.
BENCH_FILTERS: tuple[str, ...] = (
    "integral", "madgwick-imu", "madgwick-marg", "madgwick-marg-reject", "mahony-imu", "mahony-marg",
    "ekf-imu", "ekf-marg", "complementary",
)  # fmt: skip
#: Our filter -> the ahrs class it is timed against.
AHRS_PEERS = {"madgwick-marg": "Madgwick", "mahony-marg": "Mahony", "ekf-marg": "EKF"}
#: (our filter, mode, peer, peer implementation, peer mode, label) pairs of the benchmark's VQF speed-ups.
VQF_PAIRS: tuple[tuple[str, str, str, str, str, str], ...] = (
    ("madgwick-marg", "batch", "vqf-9d", "vqf", "batch", "vqf-9d updateBatch"),
    ("madgwick-imu", "batch", "vqf-6d", "vqf", "batch", "vqf-6d updateBatch"),
    ("madgwick-marg", "stream", "vqf-9d", "vqf", "stream", "vqf-9d update() per sample"),
)

#: Peers that ``imubench reproduce --budget`` adds to the paper's six filters (when installed).
BUDGET_PEERS: tuple[str, ...] = ("vqf-9d", "vqf-6d")

#: The paper's neural-network table (``tab:table_NN_results``) in its order: (approach, variant, our estimator).
PAPER_NN_ESTIMATORS: tuple[tuple[str, str, str], ...] = (
    ("Model-Free-NN", "GRU", "gru"),
    ("Model-Free-NN", "LSTM", "lstm"),
    ("Model-Free-NN", "TGCN", "tgcn"),
    ("Hybrid-Complementary-NN", "GRU", "comp-gru"),
    ("Hybrid-Complementary-NN", "LSTM", "comp-lstm"),
    ("Hybrid-Complementary-NN", "TGCN", "comp-tgcn"),
    ("Hybrid-CFF-NN", "LSTM-MG-detach", "lstm-mg-detach"),
    ("Hybrid-CFF-NN", "LSTM-MG-feedback", "lstm-mg-feedback"),
    ("Hybrid-CFF-NN", "TGCN-MG-detach", "tgcn-mg-detach"),
    ("Hybrid-CFF-NN", "TGCN-MG-feedback", "tgcn-mg-feedback"),
)

#: The paper's NN rows: ``PAPER_NN[family][estimator]``; None where the paper reports "diverged".
PAPER_NN: dict[str, dict[str, PaperRow | None]] = {
    "ergowear": {
        "gru": PaperRow(22.59, 15.73, 0.30, 0.01),
        "lstm": PaperRow(21.57, 14.97, 0.32, 0.01),
        "tgcn": PaperRow(29.20, 21.43, 0.50, 0.01),
        "comp-gru": PaperRow(21.48, 17.87, 0.43, 0.01),
        "comp-lstm": PaperRow(21.58, 18.89, 0.46, 0.01),
        "comp-tgcn": PaperRow(32.59, 23.60, 0.63, 0.01),
        "lstm-mg-detach": PaperRow(20.63, 16.45, 1.64, 0.02),
        "lstm-mg-feedback": None,
        "tgcn-mg-detach": PaperRow(21.89, 17.00, 1.84, 0.02),
        "tgcn-mg-feedback": None,
    },
    "mtwawinda": {
        "gru": PaperRow(28.07, 23.98, 0.33, 0.03),
        "lstm": PaperRow(27.97, 24.05, 0.34, 0.02),
        "tgcn": PaperRow(37.21, 34.13, 0.60, 0.02),
        "comp-gru": PaperRow(24.80, 23.15, 0.47, 0.01),
        "comp-lstm": PaperRow(24.30, 22.63, 0.49, 0.02),
        "comp-tgcn": PaperRow(38.68, 36.13, 0.74, 0.02),
        "lstm-mg-detach": PaperRow(8.08, 6.67, 1.63, 0.03),
        "lstm-mg-feedback": None,
        "tgcn-mg-detach": PaperRow(7.96, 6.72, 1.85, 0.01),
        "tgcn-mg-feedback": None,
    },
}

#: Learned networks whose one full-body streaming step ``imubench bench`` times (beside ``PAPER_NN``'s times).
BENCH_LEARNED: tuple[str, ...] = tuple(name for _, _, name in PAPER_NN_ESTIMATORS)
#: Registered peers that ``imubench bench`` times through the registry when installed (slow: short signals).
BENCH_REGISTERED_PEERS: tuple[str, ...] = ("riann", "ring")
