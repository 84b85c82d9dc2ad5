"""What a robot senses: camera frames and proprioception. The same types for sim and real arms.

Camera convention (OpenCV): x right, y down, z forward along the optical axis. A pixel (u, v)
with depth d lifts to `T_world_camera @ [d (u - cx)/fx, d (v - cy)/fy, d, 1]`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

BACKGROUND = -1  # segmentation id of pixels that belong to no object


@dataclass(frozen=True)
class CameraFrame:
    """One RGB-D image.

    rgb (H, W, 3) uint8; depth_m (H, W) float32, metres along the optical axis, NaN where
    nothing was seen; segmentation (H, W) int32 object ids (see `Observation.labels`),
    BACKGROUND elsewhere, or None when the camera gives none (a real camera); K (3, 3)
    intrinsics in pixels; T_world_camera (4, 4) the camera pose in the world (OpenCV axes).
    """

    name: str
    rgb: np.ndarray
    depth_m: np.ndarray
    segmentation: np.ndarray | None
    K: np.ndarray
    T_world_camera: np.ndarray


@dataclass(frozen=True)
class GripperState:
    """kind "vacuum": `vacuum_on` commanded suction, `holding` the cup's pressure switch reports
    a seal (an object is attached). kind "parallel": `opening_m` finger distance, `holding`
    fingers stopped on something before closing fully."""

    kind: str
    vacuum_on: bool = False
    opening_m: float = 0.0
    holding: bool = False


@dataclass(frozen=True)
class Proprioception:
    """q_rad, qd_rad_s (6,) arm joints; T_world_tcp (4, 4); tau_nm (6,) last joint torques."""

    q_rad: np.ndarray
    qd_rad_s: np.ndarray
    T_world_tcp: np.ndarray
    tau_nm: np.ndarray
    gripper: GripperState


@dataclass(frozen=True)
class Observation:
    """All cameras and the arm's own state at `time_s`.

    labels maps segmentation ids to object names (simulation only; empty on a real robot).
    """

    time_s: float
    frames: Mapping[str, CameraFrame]
    proprio: Proprioception
    labels: Mapping[int, str] = field(default_factory=dict)
