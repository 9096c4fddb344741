"""Filter-hybrid baselines (the study's ``hybrid-cff`` family): Madgwick's filter and a correction of its output.

- :mod:`baselines.cff.const`: ``madgwick-marg-const``, ``madgwick-imu-const``, the filter times one constant
  rotation per segment fitted on the training split (the trivial learned baseline a hybrid network must beat).
- :mod:`baselines.cff.estimators`: ``lstm-mg-detach``, ``tgcn-mg-detach`` (a network corrects the filter's
  output) and ``lstm-mg-feedback``, ``tgcn-mg-feedback`` (the corrected orientation is the filter's next state),
  networks in :mod:`baselines.cff.networks`, trained by :func:`imubench.training.train`; shipped weights in
  ``baselines/weights/<name>/<dataset>.pt``. docs/cff.md has the figures and the feedback study.
- ``lstm-mi-detach``, ``tgcn-mi-detach``: the detached hybrids on the IMU-only filter (``madgwick-imu``), the
  magnetometer a network input, with optional parent-relative features and a slow per-trial offset path.
"""

from importlib.util import find_spec

from baselines.cff import const

__all__ = ["const"]

# The networks are built on the training pipeline (imubench.training, issue 14); until a checkout has it,
# the constant-correction baselines still register and the networks are simply not offered.
if find_spec("imubench.training") is not None:
    from baselines.cff.estimators import (
        LSTM_MG_DETACH,
        LSTM_MG_FEEDBACK,
        LSTM_MI_DETACH,
        TGCN_MG_DETACH,
        TGCN_MG_FEEDBACK,
        TGCN_MI_DETACH,
    )
    from imubench.estimators import register_estimator

    _PAPER = "Deep Inertial Pose (Sensors 2023), Sensor Fusion, Hybrid-CFF-NN: "
    for _cls, _ref, _trained in (
        (LSTM_MG_DETACH, "LSTM-MG-detach (Madgwick MARG; the network corrects its output)", True),
        (TGCN_MG_DETACH, "TGCN-MG-detach (Madgwick MARG; the network corrects its output)", True),
        (
            LSTM_MG_FEEDBACK,
            "LSTM-MG-feedback (corrected orientation fed back into Madgwick's state; here the fed-back "
            "residual is bounded at 0.01 deg per sample and an output correction is not fed back, docs/cff.md)",
            True,
        ),
        (
            TGCN_MG_FEEDBACK,
            "TGCN-MG-feedback (corrected orientation fed back into Madgwick's state; here the fed-back "
            "residual is bounded at 0.01 deg per sample and an output correction is not fed back, docs/cff.md)",
            True,
        ),
        (
            LSTM_MI_DETACH,
            "LSTM-MG-detach's design on Madgwick's IMU-only filter (this suite's variant; the magnetometer is a "
            "network input, not a filter input)",
            True,
        ),
        (
            TGCN_MI_DETACH,
            "TGCN-MG-detach's design on Madgwick's IMU-only filter (this suite's variant; the magnetometer is a "
            "network input, not a filter input)",
            True,
        ),
    ):
        register_estimator(
            _cls.name,
            _cls,
            version="1.0",
            family="hybrid-cff",
            reference=_PAPER + _ref,
            trained_on=("synth-ergowear:train", "synth-mtwawinda:train") if _trained else (),
            baseline=True,
        )  # run-baselines skips a dataset it has no weights for
    __all__ += ["LSTM_MG_DETACH", "LSTM_MG_FEEDBACK", "LSTM_MI_DETACH", "TGCN_MG_DETACH", "TGCN_MG_FEEDBACK",
                "TGCN_MI_DETACH"]  # fmt: skip
