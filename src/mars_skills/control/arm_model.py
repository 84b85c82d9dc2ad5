"""The controller's own model of the arm: an arm-only MuJoCo model, no world around it.

A real arm's controller knows its arm (kinematics, masses, the tool), not the scene. `ArmModel`
builds the same arm as the world (`mars_skills.robots.add_robot`) on a blank `MjSpec` at the
robot's base pose, so its kinematics and rigid-body dynamics equal the world's arm exactly.
The parallel gripper's finger joints are removed and the fingers fixed at `finger_opening_m`:
the model has exactly the six arm dofs, and its mass matrix equals the world's arm block while
the world's fingers stand at that opening.

Every query takes the joint state and recomputes only when it changed (one cache entry), so
`fk`, `jacobian`, `mass_matrix` and `bias` at the same `q` cost one MuJoCo pass together.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from mars_skills.robots import (
    BASE_BODY,
    FINGER_LEFT,
    FINGER_RIGHT,
    GRIPPER_ACTUATOR,
    GRIPPER_OPENING_MAX_M,
    GRIPPER_TENDON,
    JOINT_NAMES,
    TCP_SITE,
    VACUUM_ACTUATOR,
    RobotSpec,
    add_robot,
)
from mars_skills.robots.spec import N_JOINTS

N_ARM = N_JOINTS


def _strip_fingers(spec: mujoco.MjSpec, opening_m: float) -> None:
    """Weld the parallel gripper's fingers at `opening_m` (total, both fingers) in place."""
    for eq in list(spec.equalities):
        spec.delete(eq)
    for act in list(spec.actuators):
        if act.name in (GRIPPER_ACTUATOR, VACUUM_ACTUATOR):
            spec.delete(act)
    for tendon in list(spec.tendons):
        if tendon.name == GRIPPER_TENDON:
            spec.delete(tendon)
    for name, side in ((FINGER_LEFT, 1.0), (FINGER_RIGHT, -1.0)):
        joint = spec.joint(name)
        if joint is None:
            continue
        body = spec.body(name)
        pos = np.array(body.pos, dtype=float)
        pos[1] += side * opening_m / 2  # each finger slides half the opening along ±y
        body.pos = pos.tolist()
        spec.delete(joint)


class ArmModel:
    """Kinematics and dynamics of one arm at a fixed base pose in the world.

    `ArmModel(UR10, base_pos_m=(0, -0.62, 0.4), base_quat_wxyz=(c, 0, 0, s))`,
    `ArmModel.from_pose(robot, T_world_base)`, or `ArmModel.from_model(robot, world.model)`
    to read the base pose from a compiled world.
    Joint vectors are (6,), joint 1 first, in rad and rad/s.
    """

    def __init__(
        self,
        robot: RobotSpec,
        base_pos_m: Sequence[float] = (0.0, 0.0, 0.0),
        base_quat_wxyz: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
        *,
        finger_opening_m: float = GRIPPER_OPENING_MAX_M,
    ) -> None:
        if not 0.0 <= finger_opening_m <= GRIPPER_OPENING_MAX_M:
            raise ValueError(
                f"finger_opening_m={finger_opening_m}; valid: 0 ... {GRIPPER_OPENING_MAX_M}"
            )
        self.robot = robot
        self.base_pos_m = np.array(base_pos_m, dtype=float)
        self.base_quat_wxyz = np.array(base_quat_wxyz, dtype=float)
        spec = mujoco.MjSpec()
        spec.modelname = f"arm-{robot.name}"
        add_robot(spec, robot, base_pos_m=base_pos_m, base_quat_wxyz=base_quat_wxyz)
        _strip_fingers(spec, finger_opening_m)
        self.model = spec.compile()
        self.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        self.data = mujoco.MjData(self.model)
        if self.model.nv != N_ARM or self.model.nq != N_ARM:
            raise RuntimeError(f"arm model of {robot.name} has nv={self.model.nv}, expected 6")
        joint_ids = [self.model.joint(name).id for name in JOINT_NAMES]
        if list(self.model.jnt_dofadr[joint_ids]) != list(range(N_ARM)):
            raise RuntimeError(f"arm model of {robot.name}: joints are not in chain order")
        self.tcp_site_id = int(self.model.site(TCP_SITE).id)
        self.q_min_rad = np.array(robot.q_min_rad, dtype=float)
        self.q_max_rad = np.array(robot.q_max_rad, dtype=float)
        self.qd_max_rad_s = np.array(robot.qd_max_rad_s, dtype=float)
        self.torque_max_nm = np.array(robot.torque_max_nm, dtype=float)
        self._q = np.full(N_ARM, np.nan)
        self._qd = np.full(N_ARM, np.nan)
        self._T = np.eye(4)
        self._J = np.zeros((6, N_ARM))
        self._M = np.zeros((N_ARM, N_ARM))
        self._b = np.zeros(N_ARM)

    @classmethod
    def from_pose(
        cls,
        robot: RobotSpec,
        T_world_base: np.ndarray,
        *,
        finger_opening_m: float = GRIPPER_OPENING_MAX_M,
    ) -> ArmModel:
        """The arm with `robot/base` at `T_world_base` (4, 4)."""
        T = np.asarray(T_world_base, dtype=float)
        if T.shape != (4, 4):
            raise ValueError(f"T_world_base must have shape (4, 4), got {T.shape}")
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, np.ascontiguousarray(T[:3, :3]).ravel())
        return cls(
            robot,
            base_pos_m=T[:3, 3].tolist(),
            base_quat_wxyz=quat.tolist(),
            finger_opening_m=finger_opening_m,
        )

    @classmethod
    def from_model(
        cls,
        robot: RobotSpec,
        world_model: mujoco.MjModel,
        *,
        finger_opening_m: float = GRIPPER_OPENING_MAX_M,
    ) -> ArmModel:
        """The arm at the base pose of `robot/base` in a compiled world model.

        Raises ValueError if the base is missing or not a child of the world body.
        """
        base_id = mujoco.mj_name2id(world_model, mujoco.mjtObj.mjOBJ_BODY, BASE_BODY)
        if base_id < 0 or world_model.body_parentid[base_id] != 0:
            raise ValueError(f"{BASE_BODY!r} must exist and be a child of the world body")
        return cls(
            robot,
            base_pos_m=world_model.body_pos[base_id].tolist(),
            base_quat_wxyz=world_model.body_quat[base_id].tolist(),
            finger_opening_m=finger_opening_m,
        )

    # ------------------------------------------------------------------ evaluation
    def _update(self, q_rad: np.ndarray, qd_rad_s: np.ndarray | None) -> None:
        """Recompute what depends on (q, qd); positions-only work is skipped if q is unchanged."""
        m, d = self.model, self.data
        q_changed = not np.array_equal(q_rad, self._q)
        if q_changed:
            d.qpos[:] = q_rad
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            mujoco.mj_crb(m, d)
            mujoco.mj_factorM(m, d)
            mujoco.mj_fullM(m, d, self._M)
            mujoco.mj_jacSite(m, d, self._J[:3], self._J[3:], self.tcp_site_id)
            self._T[:3, :3] = d.site_xmat[self.tcp_site_id].reshape(3, 3)
            self._T[:3, 3] = d.site_xpos[self.tcp_site_id]
            self._q[:] = q_rad
        if qd_rad_s is not None and (q_changed or not np.array_equal(qd_rad_s, self._qd)):
            d.qvel[:] = qd_rad_s
            mujoco.mj_comVel(m, d)
            mujoco.mj_rne(m, d, 0, self._b)
            self._qd[:] = qd_rad_s

    @staticmethod
    def _joints(x: np.ndarray | Sequence[float], name: str) -> np.ndarray:
        arr = np.asarray(x, dtype=float)
        if arr.shape != (N_ARM,):
            raise ValueError(f"{name} must have shape (6,), got {arr.shape}")
        return arr

    def fk(self, q_rad: np.ndarray | Sequence[float]) -> np.ndarray:
        """(4, 4) `T_world_tcp`: pose of the `robot/tcp` site (z = tool approach axis)."""
        self._update(self._joints(q_rad, "q_rad"), None)
        return self._T.copy()

    def jacobian(self, q_rad: np.ndarray | Sequence[float]) -> np.ndarray:
        """(6, 6) TCP Jacobian in the world frame: rows 0-2 linear (m/rad), 3-5 angular."""
        self._update(self._joints(q_rad, "q_rad"), None)
        return self._J.copy()

    def mass_matrix(self, q_rad: np.ndarray | Sequence[float]) -> np.ndarray:
        """(6, 6) joint-space inertia (kg·m², rotor armature included), symmetric positive
        definite."""
        self._update(self._joints(q_rad, "q_rad"), None)
        return self._M.copy()

    def bias(
        self, q_rad: np.ndarray | Sequence[float], qd_rad_s: np.ndarray | Sequence[float]
    ) -> np.ndarray:
        """(6,) Coriolis, centrifugal and gravity torques (N·m): `M q̈ + bias = τ`, without
        the joints' passive damping."""
        self._update(self._joints(q_rad, "q_rad"), self._joints(qd_rad_s, "qd_rad_s"))
        return self._b.copy()

    def solve_mass(self, q_rad: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """`M(q)⁻¹ rhs` for `rhs` (6,) or (k, 6) (one right-hand side per row), by MuJoCo's
        sparse factorization of M."""
        self._update(self._joints(q_rad, "q_rad"), None)
        rhs2 = np.ascontiguousarray(np.atleast_2d(rhs), dtype=float)
        out = np.empty_like(rhs2)
        mujoco.mj_solveM(self.model, self.data, out, rhs2)
        return out.reshape(np.shape(rhs))

    def terms(
        self, q_rad: np.ndarray, qd_rad_s: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(T_world_tcp (4, 4), J (6, 6), M (6, 6), bias (6,)) in one pass, for controllers.

        The arrays are this model's internal buffers, valid until the next query: read them,
        do not keep or modify them.
        """
        self._update(q_rad, qd_rad_s)
        return self._T, self._J, self._M, self._b
