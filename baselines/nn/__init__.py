"""The learned baselines of the Deep Inertial Pose study, registered like any user's estimator.

Model-free (``lstm``, ``gru``, ``tgcn``) and hybrid-complementary (``comp-lstm``, ``comp-gru``, ``comp-tgcn``)
networks, trained by :func:`imubench.training.train` with the paper's recipe. Shipped weights for the two
synthetic datasets live in ``baselines/weights/<name>/<dataset>.pt`` with a provenance ``.json`` beside each;
``weights=PATH`` runs your own (e.g. after ``imubench train lstm --dataset cip-ergowear``).
"""

from baselines.nn.estimators import COMP_GRU, COMP_LSTM, COMP_TGCN, GRU, LEARNED, LSTM, TGCN
from imubench.estimators import register_estimator

_TRAINED_ON = ("synth-ergowear:train", "synth-mtwawinda:train")
_PAPER = "Deep Inertial Pose (Sensors 2023), Sensor Fusion: "
for _cls, _family, _ref in (
    (LSTM, "model-free", "Model-Free-NN, LSTM (Hochreiter & Schmidhuber 1997)"),
    (GRU, "model-free", "Model-Free-NN, GRU (Cho et al. 2014)"),
    (TGCN, "model-free", "Model-Free-NN, T-GCN (Zhao et al. 2019)"),
    (COMP_LSTM, "hybrid-complementary", "Hybrid-Complementary-NN, LSTM"),
    (COMP_GRU, "hybrid-complementary", "Hybrid-Complementary-NN, GRU"),
    (COMP_TGCN, "hybrid-complementary", "Hybrid-Complementary-NN, T-GCN"),
):
    register_estimator(_cls.name, _cls, version="1.0", family=_family, reference=_PAPER + _ref,
                       trained_on=_TRAINED_ON, baseline=True)  # fmt: skip

__all__ = ["COMP_GRU", "COMP_LSTM", "COMP_TGCN", "GRU", "LEARNED", "LSTM", "TGCN"]
