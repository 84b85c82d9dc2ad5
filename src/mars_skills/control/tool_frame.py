"""The tool-frame adapter: the one embodiment-specific step between a skill and an arm.

Skills give target orientations of a canonical tool frame (z = approach into the object,
y = the axis fingers close along). Each arm's `robot/tcp` site has its own convention
(`R_tool_tcp`), and a gripper's symmetry decides which rotations about the approach axis are
equivalent: a suction cup is symmetric about z, a parallel gripper under a half turn. The
adapter picks, once per skill, the equivalent rotation nearest the arm's current orientation
(no needless wrist spin) — for the half turn, nearest the orientation the TCP would have if
the arm turned only its base towards the first target: by orientation alone a side grasp
seen from a tool-down start is a tie that a degree of perception error flips into half a
wrist turn — and applies it to every waypoint, so relative turns (a block's rotation) are
kept.

It also sets how deep the grasp point lies below the perceived surface: a suction cup seals on
the surface (0 m); parallel fingers close around the object, so their pad centre goes
`grasp_depth_m` into it (at most half the object's depth along the approach).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mars_skills.robots import RobotSpec

PARALLEL_GRASP_DEPTH_M = 0.02
"""How far (m) parallel fingers' pad centre goes past the grasped surface (at most half the
object's depth along the approach)."""


def _rz(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class ToolFrameAdapter:
    """R_tool_tcp (3, 3): the TCP site's axes in the canonical tool frame; `symmetry`:
    "continuous" (suction) or "half_turn" (parallel fingers); grasp_depth_m: how far the TCP
    goes past the grasped surface."""

    R_tool_tcp: np.ndarray
    symmetry: str
    grasp_depth_m: float = 0.0

    @staticmethod
    def for_robot(robot: RobotSpec) -> ToolFrameAdapter:
        # All three arms here build their TCP site with z along the approach and y along the
        # finger axis, so R_tool_tcp is the identity; a user's arm sets its own here.
        if robot.gripper == "vacuum":
            return ToolFrameAdapter(R_tool_tcp=np.eye(3), symmetry="continuous")
        return ToolFrameAdapter(
            R_tool_tcp=np.eye(3), symmetry="half_turn", grasp_depth_m=PARALLEL_GRASP_DEPTH_M
        )

    def grasp_depth(self, object_depth_m: float) -> float:
        """Depth (m) of the grasp point below the surface for an object this deep."""
        return min(self.grasp_depth_m, max(object_depth_m, 0.0) / 2.0)

    def _spin(self, R_world_tool: np.ndarray, R_world_tcp_now: np.ndarray) -> float:
        """The rotation about the tool z that brings the target nearest the current TCP."""
        R_rel = R_world_tool.T @ R_world_tcp_now @ self.R_tool_tcp.T
        if self.symmetry == "continuous":
            return math.atan2(R_rel[1, 0], R_rel[0, 0])
        gain = float(np.trace(_rz(math.pi).T @ R_rel) - np.trace(R_rel))
        return math.pi if gain > 0 else 0.0

    def to_tcp(
        self,
        targets_world_tool: Sequence[np.ndarray],
        R_world_tcp_now: np.ndarray,
        turn_rad: float = 0.0,
    ) -> list[np.ndarray]:
        """Map canonical tool-frame targets (4, 4) to TCP-site targets for this arm. A
        half-turn is chosen nearest the orientation the TCP would have if the arm only turned
        its base by `turn_rad` (about world z) towards the first target: the posture it keeps;
        a continuous spin nearest the current orientation."""
        if not targets_world_tool:
            return []
        # only a discrete choice can flip on a degree of error; a continuous spin (suction)
        # moves with it smoothly and stays nearest the current orientation
        R_ref = _rz(turn_rad) @ R_world_tcp_now if self.symmetry == "half_turn" else R_world_tcp_now
        theta = self._spin(targets_world_tool[0][:3, :3], R_ref)
        R_fix = _rz(theta) @ self.R_tool_tcp
        out = []
        for T in targets_world_tool:
            T2 = T.copy()
            T2[:3, :3] = T[:3, :3] @ R_fix
            out.append(T2)
        return out
