"""The parallel gripper's half-turn is chosen from the posture the arm keeps when it turns its
base towards the target: a degree of perception error in a side grasp's yaw must not flip it
(it did when the choice was nearest the current tool-down orientation, a tie)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mars_skills.control.tool_frame import ToolFrameAdapter
from mars_skills.robots import ROBOTS

# tool pointing down, turned so that a side grasp along +y is exactly a tie between the two
# half-turns by orientation alone (both a quarter turn away)
R_TIE = Rotation.from_euler("xz", [180, 90], degrees=True).as_matrix()


def _side_grasp(yaw_deg: float) -> np.ndarray:
    """A side grasp approaching along world +y (turned `yaw_deg`), fingers closing vertically."""
    z = Rotation.from_euler("z", yaw_deg, degrees=True).apply([0.0, 1.0, 0.0])
    y = np.array([0.0, 0.0, 1.0])
    T = np.eye(4)
    T[:3, :3] = np.column_stack([np.cross(y, z), y, z])
    T[:3, 3] = (0.2, -0.2, 0.35)
    return T


@pytest.mark.parametrize("turn_rad", [-1.2, -0.3, 0.3, 0.9])
def test_a_degree_of_yaw_does_not_flip_the_half_turn(turn_rad: float) -> None:
    adapter = ToolFrameAdapter.for_robot(ROBOTS["ur10e"])
    chosen = []
    for yaw in (-1.0, -0.3, 0.3, 1.0):
        T = adapter.to_tcp([_side_grasp(yaw)], R_TIE, turn_rad)[0]
        chosen.append(np.sign(T[:3, 0] @ _side_grasp(yaw)[:3, 0]))
    assert len(set(chosen)) == 1, chosen


def test_the_spin_follows_the_base_turn() -> None:
    """Turning the base half round (π) towards the target picks the other half-turn than not
    turning it: the reference orientation turns with the base."""
    adapter = ToolFrameAdapter.for_robot(ROBOTS["ur10e"])
    R_now = Rotation.from_euler("x", 180, degrees=True).as_matrix()
    T = _side_grasp(0.0)
    a = adapter.to_tcp([T], R_now, 0.0)[0]
    b = adapter.to_tcp([T], R_now, np.pi)[0]
    assert np.allclose(a[:3, 2], b[:3, 2])  # same approach
    assert np.allclose(a[:3, 0], -b[:3, 0])  # the other half-turn
