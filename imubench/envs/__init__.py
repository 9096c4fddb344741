"""Gymnasium environments: one episode per trial, perturbation wrappers, registered ids.

``TrialEnv`` and the wrappers are imported lazily, so ``import imubench`` (which registers the ids)
stays light.
"""

from __future__ import annotations

from typing import Any

from imubench.envs.registration import ENV_IDS, register_all

_LAZY = {
    "TrialEnv": "imubench.envs.trial_env",
    "InvalidActionError": "imubench.envs.trial_env",
    "MagneticDisturbance": "imubench.envs.wrappers",
    "SensorDropout": "imubench.envs.wrappers",
    "GyroBias": "imubench.envs.wrappers",
    "ExtraNoise": "imubench.envs.wrappers",
    "NoMagnetometer": "imubench.envs.wrappers",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'imubench.envs' has no attribute {name!r}")


__all__ = ["ENV_IDS", "register_all", *_LAZY]
