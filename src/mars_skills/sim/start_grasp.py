"""Start a task with an object in the gripper (a task's `start = { held = "obj" }`).

The object is teleported into the gripper where the arm is (after a reset: its home pose),
upright with respect to the tool (its +z toward the flange), and grasped the way the gripper
grasps: the vacuum seals on the object's top face against the pad, the fingers close across
its narrower horizontal side with the pads at its centre. Then the scene settles, and the
gripper's own sensor (`gripper_state().holding`) must report the object held.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from mars_skills.errors import MarsError

if TYPE_CHECKING:
    from mars_skills.sim.world import World

PAD_GAP_M = 0.001
"""The object's top face this far beyond the suction pad (the pad's contact margin is 2 mm)."""
HOLD_WHILE_CLOSING_S = 0.1
"""The object is kept in place this long while the fingers close (they take < 0.1 s)."""
SETTLE_S = 0.5


def _quat_wxyz(R: np.ndarray) -> np.ndarray:
    return np.asarray(Rotation.from_matrix(R).as_quat(scalar_first=True))


def put_in_gripper(world: World, name: str) -> None:
    """Put free object `name` into the gripper and grasp it, then settle for 0.5 s.

    Raises MarsError (naming the object and the robot) when the gripper does not report holding
    it afterwards — an object too wide for the fingers, one without a flat top for suction."""
    p_tcp, R_tcp = world.tcp_pose()
    x, y, z = R_tcp[:, 0], R_tcp[:, 1], R_tcp[:, 2]  # z: out of the tool
    world.set_object_pose(name, p_tcp, np.array([1.0, 0.0, 0.0, 0.0]))
    o = world.snapshot().objects[name]  # identity orientation: world bounds = body-frame bounds
    lo, hi = o.aabb_min_m - p_tcp, o.aabb_max_m - p_tcp
    size = hi - lo
    mid = (lo + hi) / 2
    vacuum = world.robot.gripper == "vacuum"
    if vacuum or size[0] >= size[1]:
        R_obj = np.column_stack([x, -y, -z])  # object y across the fingers (tool y)
    else:
        R_obj = np.column_stack([y, x, -z])  # object x, the narrower side, across the fingers
    if vacuum:  # the centre of the top face just beyond the pad
        p_obj = p_tcp + z * PAD_GAP_M - R_obj @ np.array([mid[0], mid[1], hi[2]])
    else:  # the centre between the pads
        p_obj = p_tcp - R_obj @ mid
    q_obj = _quat_wxyz(R_obj)
    world.set_object_pose(name, p_obj, q_obj)
    world.hold_joints()
    if vacuum:
        world.set_vacuum(True)
    else:
        world.set_gripper_opening(0.0)
        for _ in range(round(HOLD_WHILE_CLOSING_S / world.timestep_s)):
            world.set_object_pose(name, p_obj, q_obj)
            world.step()
    world.step(round(SETTLE_S / world.timestep_s))
    if not world.gripper_state().holding:
        how = "the suction cup does not seal on it" if vacuum else "the fingers do not hold it"
        raise MarsError(
            f"cannot start with {name!r} held: put into the gripper of the {world.robot.name}, "
            f"{how}"
        )


def apply_start(
    world: World,
    joints: Mapping[str, float],
    indicators: Mapping[str, bool],
    held: str | None,
    task: str | None = None,
) -> None:
    """Put a freshly reset world in a task's start state: joint values and light states, a
    settle, then `held` into the gripper. MarsError (naming `task`) when it cannot be held."""
    for name, value in joints.items():
        world.set_articulation(name, float(value))
    for name, on in indicators.items():
        world.set_indicator(name, bool(on))
    if joints or indicators:
        world.step(round(0.2 / world.timestep_s))
    if held is not None:
        try:
            put_in_gripper(world, held)
        except MarsError as e:
            where = f"task {task!r}: start.held: " if task else ""
            raise MarsError(f"{where}{e}") from None
