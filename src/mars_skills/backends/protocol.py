"""The backend seam: what the executor, perception and the loop need from a robot and a camera.

A MuJoCo world is one implementation (`sim.world.World` is an `Arm`, `sim.render.Cameras` a
`CameraSource`); a lab arm over its vendor protocol (`backends/cri/`) is another. Everything
above this seam (control, scene, loop, agents) depends only on these few methods, never on a
simulator's state.

Units: joints in rad and rad/s (our convention: `RobotSpec`'s DH zero), torques in N·m,
positions in m in the world frame, time in s on the arm's own clock.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, Protocol, runtime_checkable

import numpy as np

from mars_skills.observation import GripperState, Observation
from mars_skills.robots import RobotSpec

if TYPE_CHECKING:
    from mars_skills.control.report import ExecutionReport
    from mars_skills.scene.graph import SceneGraph
    from mars_skills.sensing import Sensing
    from mars_skills.sim.scene_spec import SceneSpec
    from mars_skills.sim.tasks.task import Task
    from mars_skills.skill import Plan, Skill


@dataclass(frozen=True)
class ArmFault:
    """What an arm's own controller stopped or held it for: `joint_limit` (a joint at its
    limit while the motion asks past it) or `contact` (held back from its set-point, pushing
    against something), with a one-line reason."""

    kind: Literal["joint_limit", "contact"]
    reason: str


@runtime_checkable
class Arm(Protocol):
    """One arm with its gripper.

    - `step(n)` is the clock: it lets `n` control ticks of `timestep_s` pass (physics in
      simulation; waiting for real time on a lab arm) while the last command holds.
    - `hold_joints(q, qd)` streams a joint target with velocity feed-forward; the arm's own
      joint controller tracks it until the next command.
    - `set_joint_torques` exists only where `torque_mode` is True (OSC needs it; a position-
      controlled arm refuses OSC skills with that reason).
    - `state_key()` changes whenever the arm or the scene may have changed (a cache key for
      perception: one scene graph per instant).
    - `fault()` is a condition the arm's own controller reports that ends the skill (a joint
      held at its limit while the motion asks past it; the arm held back from its set-point
      by a contact); None when there is none. The executor stops the skill with it.
    """

    robot: RobotSpec

    @property
    def T_world_base(self) -> np.ndarray: ...  # (4, 4)

    @property
    def time_s(self) -> float: ...

    @property
    def timestep_s(self) -> float: ...

    @property
    def torque_mode(self) -> bool: ...

    def step(self, n: int = 1) -> None: ...

    def joint_positions(self) -> np.ndarray: ...  # (6,) rad

    def joint_velocities(self) -> np.ndarray: ...  # (6,) rad/s

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]: ...  # p (3,) m, R (3, 3)

    def external_force_n(self) -> float: ...  # contact force estimate at the tool, N

    def hold_joints(
        self, q_rad: np.ndarray | None = None, qd_rad_s: np.ndarray | None = None
    ) -> None: ...  # None: hold where the arm is

    def set_joint_torques(self, tau_nm: np.ndarray) -> None: ...

    def set_gripper_closed(self, closed: bool) -> None: ...  # fingers shut / vacuum on

    def gripper_state(self) -> GripperState: ...  # and its sensor (holding, opening, vacuum)

    def state_key(self) -> Hashable: ...

    def fault(self) -> ArmFault | None: ...  # what the arm's own controller reports, or None


@runtime_checkable
class CameraSource(Protocol):
    """RGB-D frames with their intrinsics `K`, `T_world_camera` (the calibrated pose) and the
    time they were taken, plus the arm's proprioception at that time."""

    @property
    def names(self) -> list[str]: ...

    def observe(
        self, cameras: Iterable[str] | None = None, modes: Iterable[str] = ...
    ) -> Observation: ...


@runtime_checkable
class Episode(Protocol):
    """Where a trial starts. In simulation `reset(seed)` is automatic; in a lab a person resets
    the scene and `reset` asks and waits."""

    def reset(self, seed: int) -> None: ...


@runtime_checkable
class Backend(Episode, Protocol):
    """What the MARS loop drives: an episode with a perceived scene, a picture, skill
    execution and a way home. `mark_start()` / `task_done(task)` are the task oracle's
    (simulator ground truth in simulation; a lab scores on request): they only score, and no
    agent, executor or check reads them."""

    @property
    def scene(self) -> SceneSpec: ...  # the scene file's declarations

    @property
    def robot(self) -> RobotSpec: ...

    @property
    def sensing(self) -> Sensing: ...  # recorded with every figure

    def graph(self, colour: bool = True) -> SceneGraph: ...

    def image(self) -> np.ndarray: ...  # RGB (H, W, 3) uint8 for the planner and the trace

    def run(self, doc: Skill | Plan) -> list[ExecutionReport]: ...

    def home(self) -> bool: ...

    def settle(self, seconds: float) -> None: ...

    def mark_start(self) -> None: ...  # the scene now is the start task oracles compare with

    def task_done(self, task: Task) -> bool: ...  # task's oracle: the start mark against now
