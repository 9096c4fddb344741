"""The simulator of CIP-like datasets (``synth-ergowear``, ``synth-mtwawinda``): the suite's embedded default.

Physically driven: joint-angle motion of a scaled skeleton → sensor kinematics (gyro = sensor angular
velocity, acc = specific force from the sensor position's second derivative, mag = field model at the
sensor) → hardware errors of a profile → the paper's pre-processing (:mod:`imubench.data.preprocess`).
Outputs follow the suite conventions: quaternions (w, x, y, z) segment→NWU world, identity in the T-pose,
arrays ``(T, S, C)``, acc in g, gyr rad/s, mag normalised.
"""

from imubench.data.synth.generate import DEFAULT_SCALE, GENERATOR_VERSION, generate_dataset, resolve_scale
from imubench.data.synth.profiles import MPU9250_GARMENT, MTW_AWINDA, PROFILES, HardwareProfile

__all__ = [
    "DEFAULT_SCALE",
    "GENERATOR_VERSION",
    "MPU9250_GARMENT",
    "MTW_AWINDA",
    "PROFILES",
    "HardwareProfile",
    "generate_dataset",
    "resolve_scale",
]
