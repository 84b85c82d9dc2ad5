"""Operational-space control (Khatib) in joint torques, with axis-wise stiffness and force gains.

    F = (1 − f) ⊙ Λ K e − Λ D ẋ + f ⊙ F_target
    τ = Jᵀ F + Nᵀ M (k_n (q_null − q) − 2√k_n q̇) + bias

e = (p_target − p, log(R_target Rᵀ)) is the TCP pose error in the world frame [m, rad],
ẋ = J q̇ the TCP twist, Λ = (J M⁻¹ Jᵀ)⁻¹ the task-space inertia, D = 2ζ√K, f the per-axis
force gain and Nᵀ = I − Jᵀ Λ J M⁻¹ the dynamically consistent null-space projector (non-zero
only near singularities for a 6-dof arm).

With f = 0 this is Khatib's OSC, τ = Jᵀ Λ (K e − D ẋ) + bias: every axis closes the loop
ẍ = K e − D ẋ, so the same gains give the same motion on every embodiment (the UR10's ~10 kg of
apparent TCP mass and the ReBeL's ~3 kg alike), which keeps skills portable across robots.
An axis with force gain f gets f·F_target feed-forward and only (1 − f) of the stiffness
wrench: Λ couples the axes, so without this selection a pose error that friction holds in x
would leak into the force pressed along z (measured on the UR10: 30 N commanded, 36-47 N
pressed). The damping −Λ D ẋ stays on every axis; it vanishes at rest, where the contact
force along a pure force axis (f = 1) equals F_target.

Λ is inverted with eigenvalue damping, so a direction that loses rank near a singularity gets
no feedback force instead of an unbounded one (status SINGULAR).
"""

from __future__ import annotations

import enum
import functools
from dataclasses import dataclass

import numpy as np

from mars_skills.control.arm_model import N_ARM, ArmModel
from mars_skills.control.se3 import rotation_vector

Vec6 = tuple[float, float, float, float, float, float]

_EIG_DAMPING = 2e-4
"""Damping of the eigenvalues s of J M⁻¹ Jᵀ [1/kg or 1/(kg·m²)]: Λ uses s / (s² + ε²). Regular
poses have s ≥ 1e-3, where this changes Λ by < 4 %; at s → 0 the direction drops out."""
_SINGULAR_EIG = 1e-3
"""SINGULAR when an eigenvalue of J M⁻¹ Jᵀ falls below this (an apparent mass > 1000 kg)."""


class OSCStatus(enum.Enum):
    OK = "ok"
    SATURATED = "saturated"
    """The wrench (max_wrench) or the torques (torque limits) were clipped."""
    SINGULAR = "singular"
    """Near a kinematic singularity: the lost direction gets no feedback (takes precedence
    over SATURATED)."""
    INVALID_INPUT = "invalid_input"
    """A non-finite input; `tau_nm` is the bias torque if q and q̇ are finite, else zeros."""


@dataclass(frozen=True)
class OSCGains:
    """Per-axis gains, translational x, y, z first, then rotational x, y, z (world frame).

    stiffness K (6,): per unit task-space inertia, 1/s² (N/m per kg, N·m/rad per kg·m²); the
        axis' natural frequency is √K rad/s; 0 removes position feedback (and damping).
    damping_ratio ζ: D = 2ζ√K per axis.
    force_gain f (6,) in [0, 1]: share of the target wrench applied feed-forward per axis; the
        axis keeps (1 − f) of its stiffness (f = 1: pure force control along it).
    nullspace_stiffness k_n (1/s²): posture pull toward q_null inside the null space.
    max_wrench (6,): clip of the commanded wrench per axis [N, N·m].
    """

    stiffness: Vec6 = (400.0, 400.0, 400.0, 400.0, 400.0, 400.0)
    damping_ratio: float = 1.0
    force_gain: Vec6 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    nullspace_stiffness: float = 10.0
    max_wrench: Vec6 = (400.0, 400.0, 400.0, 60.0, 60.0, 60.0)

    def __post_init__(self) -> None:
        for name in ("stiffness", "force_gain", "max_wrench"):
            values = getattr(self, name)
            if len(values) != 6 or not all(np.isfinite(values)):
                raise ValueError(f"OSCGains.{name}={values}; need 6 finite values")
            object.__setattr__(self, name, tuple(float(x) for x in values))  # hashable
        if min(self.stiffness) < 0:
            raise ValueError(f"OSCGains.stiffness={self.stiffness}; values must be ≥ 0")
        if not all(0.0 <= f <= 1.0 for f in self.force_gain):
            raise ValueError(f"OSCGains.force_gain={self.force_gain}; values must be in [0, 1]")
        if min(self.max_wrench) <= 0:
            raise ValueError(f"OSCGains.max_wrench={self.max_wrench}; values must be > 0")
        if not self.damping_ratio >= 0 or not self.nullspace_stiffness >= 0:
            raise ValueError(
                f"OSCGains: damping_ratio={self.damping_ratio}, nullspace_stiffness="
                f"{self.nullspace_stiffness}; both must be ≥ 0"
            )


@dataclass(frozen=True)
class OSCResult:
    """tau_nm (6,) joint torques, clipped to the limits; pose_error (6,) e [m, rad];
    wrench_cmd (6,) the task-space wrench actually applied [N, N·m] (after max_wrench)."""

    status: OSCStatus
    tau_nm: np.ndarray
    pose_error: np.ndarray
    wrench_cmd: np.ndarray


@functools.lru_cache(maxsize=64)
def _gain_arrays(gains: OSCGains) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    K = np.array(gains.stiffness, dtype=float)
    D = 2.0 * gains.damping_ratio * np.sqrt(K)
    for a in (K, D):
        a.flags.writeable = False
    f = np.array(gains.force_gain, dtype=float)
    w = np.array(gains.max_wrench, dtype=float)
    f.flags.writeable = w.flags.writeable = False
    return K, D, f, w


def pose_error(T_world_tcp: np.ndarray, T_world_target: np.ndarray) -> np.ndarray:
    """(6,) (p_target − p [m], rotation vector of R_target Rᵀ [rad], world frame, |·| ≤ π)."""
    e = np.empty(6)
    e[:3] = T_world_target[:3, 3] - T_world_tcp[:3, 3]
    e[3:] = rotation_vector(T_world_tcp[:3, :3], T_world_target[:3, :3])
    return e


def _invalid(arm: ArmModel, q: np.ndarray, qd: np.ndarray) -> OSCResult:
    ok = q.shape == (N_ARM,) and qd.shape == (N_ARM,) and np.isfinite(q).all()
    tau = arm.bias(q, qd) if ok and np.isfinite(qd).all() else np.zeros(N_ARM)
    return OSCResult(OSCStatus.INVALID_INPUT, tau, np.zeros(6), np.zeros(6))


def osc_torques(
    arm: ArmModel,
    q_rad: np.ndarray,
    qd_rad_s: np.ndarray,
    T_world_target: np.ndarray,
    wrench_target_world: np.ndarray,
    gains: OSCGains,
    torque_max_nm: np.ndarray | None = None,
    q_null_rad: np.ndarray | None = None,
) -> OSCResult:
    """One OSC step: joint torques (6,) N·m that drive the TCP to `T_world_target` (4, 4) and
    apply `wrench_target_world` (6,) [N, N·m, at the TCP, world frame: what the tool exerts on
    the environment] scaled by `gains.force_gain`.

    `torque_max_nm` (6,) defaults to the robot's limits, `q_null_rad` (6,) to its home posture.
    Never raises on bad numbers: a non-finite input gives INVALID_INPUT; wrong shapes raise
    ValueError (a programming error).
    """
    q = np.asarray(q_rad, dtype=float)
    qd = np.asarray(qd_rad_s, dtype=float)
    T_target = np.asarray(T_world_target, dtype=float)
    F_target = np.asarray(wrench_target_world, dtype=float)
    tau_max = arm.torque_max_nm if torque_max_nm is None else np.asarray(torque_max_nm, float)
    q_null = (
        np.asarray(arm.robot.q_home_rad, dtype=float)
        if q_null_rad is None
        else np.asarray(q_null_rad, dtype=float)
    )
    shapes = (q.shape, qd.shape, T_target.shape, F_target.shape, tau_max.shape, q_null.shape)
    if shapes != ((6,), (6,), (4, 4), (6,), (6,), (6,)):
        raise ValueError(
            "osc_torques: shapes (q, qd, T_world_target, wrench, torque_max, q_null) = "
            f"{shapes}; need ((6,), (6,), (4, 4), (6,), (6,), (6,))"
        )
    finite = (
        np.isfinite(q).all()
        and np.isfinite(qd).all()
        and np.isfinite(T_target).all()
        and np.isfinite(F_target).all()
        and np.isfinite(q_null).all()
    )
    if not finite:
        return _invalid(arm, q, qd)

    K, D, f, w_max = _gain_arrays(gains)
    T, J, M, bias = arm.terms(q, qd)
    e = pose_error(T, T_target)
    xd = J @ qd

    JMinv = arm.solve_mass(q, J)  # rows: M⁻¹ J_iᵀ, i.e. (J M⁻¹) since M is symmetric
    s, V = np.linalg.eigh(JMinv @ J.T)
    Lam = (V * (s / (s * s + _EIG_DAMPING**2))) @ V.T
    singular = bool(s[0] < _SINGULAR_EIG)

    # Known limit: the pose error on a force-controlled axis still reaches the other axes
    # through Λ's off-diagonal terms, so keep that axis' setpoint near the contact (a setpoint
    # centimetres behind a surface tilts and slides the tool); masking it before Λ as well
    # decouples the axes but let the tool drift 6 mm under a 30 N press in the closed-loop test.
    wrench = (1.0 - f) * (Lam @ (K * e)) - Lam @ (D * xd) + f * F_target
    wrench_cmd = np.clip(wrench, -w_max, w_max)
    saturated = not np.array_equal(wrench_cmd, wrench)

    tau = J.T @ wrench_cmd + bias
    if gains.nullspace_stiffness > 0.0:
        kn = gains.nullspace_stiffness
        tau0 = M @ (kn * (q_null - q) - 2.0 * np.sqrt(kn) * qd)
        tau += tau0 - J.T @ (Lam @ (JMinv @ tau0))
    tau_cmd = np.clip(tau, -tau_max, tau_max)
    saturated = saturated or not np.array_equal(tau_cmd, tau)

    if singular:
        status = OSCStatus.SINGULAR
    elif saturated:
        status = OSCStatus.SATURATED
    else:
        status = OSCStatus.OK
    return OSCResult(status, tau_cmd, e, wrench_cmd)
