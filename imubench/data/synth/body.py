"""Simulated bodies: skeleton geometry, joint degrees of freedom and forward kinematics.

Every segment frame is aligned with the NWU world in the T-pose (x forward/north, y left/west, z up), so
global segment orientations are identity in the T-pose, as in the reference data. A joint rotates a child
relative to its parent by a product of elementary rotations (one per degree of freedom, angle 0 in the
T-pose). Bone lengths are the defaults of :mod:`imubench.data.segments` scaled by subject height.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from imubench.data.segments import ERGOWEAR, MTWAWINDA, SegmentSet
from imubench.rotations_numba import qmul_tuple, qrotate_tuple

Array = NDArray[np.float64]

#: Height (m) the default bone lengths describe (the paper's mean subject height).
REFERENCE_HEIGHT = 1.71
#: Pelvis origin (hip joint centre) height in the T-pose, per metre of body height.
PELVIS_HEIGHT_RATIO = 0.56

_AX = {"x": np.array([1.0, 0.0, 0.0]), "y": np.array([0.0, 1.0, 0.0]), "z": np.array([0.0, 0.0, 1.0])}


@dataclass(frozen=True)
class Dof:
    """One joint degree of freedom: rotation of ``sign * angle`` about the parent-side ``axis``.

    ``lo``/``hi`` is the anatomical range in degrees; ``npose`` the angle (deg) in the N-pose.
    """

    name: str
    axis: str
    sign: float
    lo: float
    hi: float
    npose: float = 0.0


def _spine() -> tuple[Dof, ...]:
    return (Dof("flex", "y", 1, -25, 75), Dof("lat", "x", 1, -35, 35), Dof("twist", "z", 1, -40, 40))


def _neck() -> tuple[Dof, ...]:
    return (Dof("flex", "y", 1, -45, 65), Dof("lat", "x", 1, -40, 40), Dof("twist", "z", 1, -70, 70))


def _upper_arm(side: float) -> tuple[Dof, ...]:
    # Ry(-flex) ⊗ Rx(side·down) ⊗ Ry(side·rot): 'down' = 90° hangs the arm, flex swings it forward.
    return (
        Dof("flex", "y", -1, -50, 170),
        Dof("down", "x", side, -80, 100, npose=90.0),
        Dof("rot", "y", side, -70, 70),
    )


def _forearm(side: float) -> tuple[Dof, ...]:
    return (Dof("elbow", "z", side, 0, 145, npose=5.0), Dof("pron", "y", side, -80, 80))


def _hand(side: float) -> tuple[Dof, ...]:
    return (Dof("wflex", "x", side, -70, 80), Dof("dev", "z", side, -30, 25))


def _shoulder(side: float) -> tuple[Dof, ...]:
    return (Dof("elev", "x", -side, -10, 30), Dof("prot", "z", side, -20, 25))


def _upper_leg(side: float) -> tuple[Dof, ...]:
    return (Dof("flex", "y", -1, -25, 120), Dof("abd", "x", -side, -25, 45), Dof("rot", "z", side, -40, 40))


def _lower_leg() -> tuple[Dof, ...]:
    return (Dof("knee", "y", 1, 0, 140, npose=2.0),)


def _foot(side: float) -> tuple[Dof, ...]:
    return (Dof("dorsi", "y", -1, -45, 25), Dof("inv", "x", side, -20, 20))


@dataclass(frozen=True)
class SkeletonModel:
    """Geometry and joints of one segment set, at the reference height.

    ``offsets[i]`` is the origin of segment ``i`` in its parent's frame (m; the root's is its T-pose height),
    ``bones[i]`` the vector from the origin to the segment's distal end in its own frame (m),
    ``joints[i]`` the degrees of freedom of segment ``i`` relative to its parent (the root has none here:
    the pelvis is driven by the root channels, see :data:`ROOT_CHANNELS`).
    """

    segset: SegmentSet
    offsets: Array
    bones: Array
    joints: tuple[tuple[Dof, ...], ...]

    @property
    def segments(self) -> tuple[str, ...]:
        return self.segset.segments

    @property
    def parents(self) -> tuple[int, ...]:
        return self.segset.parents

    def channel_names(self) -> list[str]:
        """Names of every motion channel: the root channels, then ``segment.dof`` for each joint."""
        names = list(ROOT_CHANNELS)
        for seg, dofs in zip(self.segments, self.joints, strict=True):
            names += [f"{seg}.{d.name}" for d in dofs]
        return names

    def dofs(self) -> list[Dof]:
        """Every joint DOF in channel order (after the root channels)."""
        return [d for dofs in self.joints for d in dofs]


#: Root channels: pelvis position x, y, z (m, world) and heading, pitch, roll (deg; Rz·Ry·Rx).
ROOT_CHANNELS = ("root.x", "root.y", "root.z", "root.heading", "root.pitch", "root.roll")


def _lengths(segset: SegmentSet) -> dict[str, float]:
    return dict(zip(segset.segments, segset.lengths, strict=True))


def _ergowear() -> SkeletonModel:
    L = _lengths(ERGOWEAR)
    # The scapular bone (0.15 m from the neck, about 10° below horizontal) places the shoulder joints.
    sh = (0.0, 0.148, L["t8"] - 0.026)
    offsets = {
        "pelvis": (0.0, 0.0, PELVIS_HEIGHT_RATIO * REFERENCE_HEIGHT),
        "t8": (0.0, 0.0, L["pelvis"]),
        "neck": (0.0, 0.0, L["t8"]),
        "right_upper_arm": (sh[0], -sh[1], sh[2]),
        "right_forearm": (0.0, -L["right_upper_arm"], 0.0),
        "right_hand": (0.0, -L["right_forearm"], 0.0),
        "left_upper_arm": sh,
        "left_forearm": (0.0, L["left_upper_arm"], 0.0),
        "left_hand": (0.0, L["left_forearm"], 0.0),
    }
    joints = {
        "pelvis": (),
        "t8": _spine(),
        "neck": _neck(),
        "right_upper_arm": _upper_arm(1.0),
        "right_forearm": _forearm(1.0),
        "right_hand": _hand(1.0),
        "left_upper_arm": _upper_arm(-1.0),
        "left_forearm": _forearm(-1.0),
        "left_hand": _hand(-1.0),
    }
    return _build(ERGOWEAR, offsets, joints)


def _mtwawinda() -> SkeletonModel:
    L = _lengths(MTWAWINDA)
    offsets = {
        "pelvis": (0.0, 0.0, PELVIS_HEIGHT_RATIO * REFERENCE_HEIGHT),
        "stern": (0.0, 0.0, L["pelvis"]),
        "head": (0.0, 0.0, L["stern"]),
        "right_shoulder": (0.0, -0.05, L["stern"] - 0.03),
        "right_upper_arm": (0.0, -L["right_shoulder"], 0.0),
        "right_forearm": (0.0, -L["right_upper_arm"], 0.0),
        "right_hand": (0.0, -L["right_forearm"], 0.0),
        "left_shoulder": (0.0, 0.05, L["stern"] - 0.03),
        "left_upper_arm": (0.0, L["left_shoulder"], 0.0),
        "left_forearm": (0.0, L["left_upper_arm"], 0.0),
        "left_hand": (0.0, L["left_forearm"], 0.0),
        "right_upper_leg": (0.0, -0.10, 0.0),
        "right_lower_leg": (0.0, 0.0, -L["right_upper_leg"]),
        "right_foot": (0.0, 0.0, -L["right_lower_leg"]),
        "left_upper_leg": (0.0, 0.10, 0.0),
        "left_lower_leg": (0.0, 0.0, -L["left_upper_leg"]),
        "left_foot": (0.0, 0.0, -L["left_lower_leg"]),
    }
    joints = {
        "pelvis": (),
        "stern": _spine(),
        "head": _neck(),
        "right_shoulder": _shoulder(1.0),
        "right_upper_arm": _upper_arm(1.0),
        "right_forearm": _forearm(1.0),
        "right_hand": _hand(1.0),
        "left_shoulder": _shoulder(-1.0),
        "left_upper_arm": _upper_arm(-1.0),
        "left_forearm": _forearm(-1.0),
        "left_hand": _hand(-1.0),
        "right_upper_leg": _upper_leg(1.0),
        "right_lower_leg": _lower_leg(),
        "right_foot": _foot(1.0),
        "left_upper_leg": _upper_leg(-1.0),
        "left_lower_leg": _lower_leg(),
        "left_foot": _foot(-1.0),
    }
    return _build(MTWAWINDA, offsets, joints)


def _bone(name: str, length: float) -> tuple[float, float, float]:
    if "upper_leg" in name or "lower_leg" in name:
        return (0.0, 0.0, -length)
    if "foot" in name:
        return (length, 0.0, -0.04)
    if name.startswith("right"):
        return (0.0, -length, 0.0)
    if name.startswith("left"):
        return (0.0, length, 0.0)
    return (0.0, 0.0, length)


def _build(
    segset: SegmentSet, offsets: dict[str, tuple[float, ...]], joints: dict[str, tuple[Dof, ...]]
) -> SkeletonModel:
    L = _lengths(segset)
    return SkeletonModel(
        segset=segset,
        offsets=np.array([offsets[s] for s in segset.segments], dtype=np.float64),
        bones=np.array([_bone(s, L[s]) for s in segset.segments], dtype=np.float64),
        joints=tuple(joints[s] for s in segset.segments),
    )


SKELETONS: dict[str, SkeletonModel] = {"ergowear": _ergowear(), "mtwawinda": _mtwawinda()}


@dataclass(frozen=True)
class Body:
    """A subject's body: a skeleton model scaled to ``height`` (m)."""

    model: SkeletonModel
    height: float

    @property
    def scale(self) -> float:
        return self.height / REFERENCE_HEIGHT

    @property
    def offsets(self) -> Array:
        return self.model.offsets * self.scale

    @property
    def bones(self) -> Array:
        return self.model.bones * self.scale


_AXIS_INDEX = {"x": 1, "y": 2, "z": 3}


# Compiled quaternion helpers of the simulator. Each one performs exactly the floating-point operations of
# its :mod:`imubench.rotations` counterpart in the same order (IEEE +, −, ×, / are correctly rounded and
# numba neither contracts to FMA nor reassociates without fastmath), so the results are bit for bit the
# same; they only drop numpy's temporaries and per-call overhead. Quaternions are ``(w, x, y, z)`` tuples.


@njit(cache=True, inline="always")
def _qelem(axis, c, s):  # pragma: no cover - compiled
    """Elementary rotation ``(c, s·e_axis)`` (``axis`` 1, 2, 3 = x, y, z; ``c``/``s`` the half-angle cos/sin)."""
    if axis == 1:
        return (c, s, 0.0, 0.0)
    if axis == 2:
        return (c, 0.0, s, 0.0)
    return (c, 0.0, 0.0, s)


@njit(cache=True)
def _fk_kernel(cos_h, sin_h, axes, seg_start, parents, offsets, root_pos, quat, pos):  # pragma: no cover
    """The forward-kinematics chain of every sample into ``quat`` ``(M, S, 4)`` and ``pos`` ``(M, S, 3)``.

    ``cos_h``/``sin_h`` ``(M, 3 + J)``: cos/sin of the half angles (rad) of the root heading, pitch, roll and
    of the ``J`` joint DOFs (sign applied); ``axes`` ``(J,)`` their axes (1, 2, 3 = x, y, z); segment ``i``
    owns DOFs ``seg_start[i]:seg_start[i + 1]``; ``parents`` ``(S,)``, ``offsets`` ``(S, 3)`` m (parent frame),
    ``root_pos`` ``(M, 3)`` m. Same products in the same order as the numpy chain (a DOF-less joint is the
    identity, multiplied all the same).
    """
    n = cos_h.shape[0]
    n_seg = parents.shape[0]
    for m in range(n):
        q_yx = qmul_tuple((cos_h[m, 1], 0.0, sin_h[m, 1], 0.0), (cos_h[m, 2], sin_h[m, 2], 0.0, 0.0))
        q = qmul_tuple((cos_h[m, 0], 0.0, 0.0, sin_h[m, 0]), q_yx)
        quat[m, 0, 0], quat[m, 0, 1], quat[m, 0, 2], quat[m, 0, 3] = q
        pos[m, 0, 0], pos[m, 0, 1], pos[m, 0, 2] = root_pos[m, 0], root_pos[m, 1], root_pos[m, 2]
        for i in range(1, n_seg):
            j0, j1 = seg_start[i], seg_start[i + 1]
            local = (1.0, 0.0, 0.0, 0.0)
            if j1 > j0:
                local = _qelem(axes[j0], cos_h[m, 3 + j0], sin_h[m, 3 + j0])
                for j in range(j0 + 1, j1):
                    local = qmul_tuple(local, _qelem(axes[j], cos_h[m, 3 + j], sin_h[m, 3 + j]))
            par = parents[i]
            qp = (quat[m, par, 0], quat[m, par, 1], quat[m, par, 2], quat[m, par, 3])
            quat[m, i, 0], quat[m, i, 1], quat[m, i, 2], quat[m, i, 3] = qmul_tuple(qp, local)
            r0, r1, r2 = qrotate_tuple(qp, offsets[i, 0], offsets[i, 1], offsets[i, 2])
            pos[m, i, 0] = pos[m, par, 0] + r0
            pos[m, i, 1] = pos[m, par, 1] + r1
            pos[m, i, 2] = pos[m, par, 2] + r2


def forward_kinematics(body: Body, channels: Array) -> tuple[Array, Array]:
    """Global segment orientations and origins from motion channels.

    ``channels`` is ``(M, C)`` in :meth:`SkeletonModel.channel_names` order (root position in m, all
    angles in degrees). Returns ``quat`` ``(M, S, 4)`` (w, x, y, z, segment→NWU world; identity in the
    T-pose) and ``pos`` ``(M, S, 3)`` segment origins in m.
    """
    model = body.model
    ch = np.asarray(channels, dtype=np.float64)
    n_expected = len(ROOT_CHANNELS) + len(model.dofs())
    if ch.ndim != 2 or ch.shape[1] != n_expected:
        raise ValueError(f"channels must be (M, {n_expected}) for {model.segset.name}, got shape {ch.shape}")
    M, S = ch.shape[0], len(model.segments)
    quat = np.empty((M, S, 4))
    pos = np.empty((M, S, 3))
    # Root (Rz·Ry·Rx) then each joint's DOFs, in channel order; the chain itself runs compiled. cos/sin stay
    # numpy's (a compiled libm call could round differently from numpy's SIMD loops).
    dofs = [d for seg_dofs in model.joints[1:] for d in seg_dofs]
    signs = np.array([1.0, 1.0, 1.0] + [float(d.sign) for d in dofs])
    half = 0.5 * (signs * np.deg2rad(ch[:, 3:]))
    seg_start = np.zeros(S + 1, dtype=np.int64)
    seg_start[2:] = np.cumsum([len(model.joints[i]) for i in range(1, S)])
    _fk_kernel(
        np.cos(half),
        np.sin(half),
        np.array([_AXIS_INDEX[d.axis] for d in dofs], dtype=np.int64),
        seg_start,
        np.asarray(model.parents, dtype=np.int64),
        np.ascontiguousarray(body.offsets),
        np.ascontiguousarray(ch[:, :3]),
        quat,
        pos,
    )
    return quat, pos


def npose_channels(model: SkeletonModel) -> Array:
    """Channel vector ``(C,)`` of the N-pose at the origin (root height at the reference height)."""
    c = np.zeros(len(model.channel_names()))
    c[2] = model.offsets[0, 2]
    c[len(ROOT_CHANNELS) :] = [d.npose for d in model.dofs()]
    return c
