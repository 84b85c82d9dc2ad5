"""An Intel RealSense as a camera-link `FrameFeed` (optional extra `realsense`: pyrealsense2).

`RealSenseFeed` streams colour and depth, aligns depth to the colour image (so one `K` holds
for both), converts depth to metres with the device's depth scale and marks invalid pixels
(the sensor's 0) as NaN. The camera's pose in the world, `T_world_camera` (4, 4, m, OpenCV
axes), comes from an extrinsic calibration you made (a hand-eye or board calibration): a JSON
file `{"T_world_camera": [[...4 rows...]]}`. Serve it with `mars camera serve --realsense`.

pyrealsense2 is imported only when a feed is made; without it the error says how to install.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from mars_skills.backends.camera_link import CameraFeedError
from mars_skills.errors import MarsError
from mars_skills.observation import CameraFrame

INSTALL_HINT = "install the RealSense SDK's Python package: pip install 'mars-skills[realsense]'"


def load_extrinsics(path: str | Path) -> np.ndarray:
    """`T_world_camera` (4, 4) from a JSON calibration file; one-line MarsError otherwise."""
    p = Path(path)
    try:
        raw = json.loads(p.read_text())
        T = np.asarray(raw["T_world_camera"], dtype=float)
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise MarsError(
            f"{p}: cannot read T_world_camera ({type(e).__name__}: {e}); write "
            '{"T_world_camera": [[r00, r01, r02, x], [..], [..], [0, 0, 0, 1]]} in metres'
        ) from None
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise MarsError(f"{p}: T_world_camera must be a finite 4×4 matrix, got shape {T.shape}")
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-3) or np.linalg.det(R) < 0:
        raise MarsError(f"{p}: T_world_camera's rotation block is not a rotation")
    return T


def _import_rs() -> Any:
    try:
        import pyrealsense2 as rs
    except ModuleNotFoundError:
        raise MarsError(f"--realsense needs pyrealsense2: {INSTALL_HINT}") from None
    except ImportError as e:  # installed, but a system library is missing (libusb)
        raise MarsError(
            f"pyrealsense2 is installed but does not load ({e}); install the system library it "
            "names (Debian/Ubuntu: apt-get install libusb-1.0-0)"
        ) from None
    return rs


class RealSenseFeed:
    """One RealSense (`serial`, or the first found) as camera `name`, at `width`×`height` and
    `fps`, posed at `T_world_camera`. `close()` stops the pipeline."""

    def __init__(
        self,
        T_world_camera: np.ndarray,
        *,
        name: str = "realsense",
        serial: str | None = None,
        width: int = 640,
        height: int = 480,
        fps: int = 30,
    ) -> None:
        rs = _import_rs()
        self.name, self.T_world_camera = name, np.asarray(T_world_camera, float)
        self._rs = rs
        config = rs.config()
        if serial:
            config.enable_device(serial)
        config.enable_stream(rs.stream.depth, width, height, rs.format.z16, fps)
        config.enable_stream(rs.stream.color, width, height, rs.format.rgb8, fps)
        self._pipeline = rs.pipeline()
        try:
            profile = self._pipeline.start(config)
        except RuntimeError as e:
            raise MarsError(
                f"cannot start the RealSense{f' {serial}' if serial else ''}: {e}; check it is "
                f"plugged in (USB 3) and supports {width}x{height} at {fps} fps"
            ) from None
        self._depth_scale = float(profile.get_device().first_depth_sensor().get_depth_scale())
        self._align = rs.align(rs.stream.color)
        intr = profile.get_stream(rs.stream.color).as_video_stream_profile().get_intrinsics()
        self.K = np.array([[intr.fx, 0.0, intr.ppx], [0.0, intr.fy, intr.ppy], [0.0, 0.0, 1.0]])

    @property
    def names(self) -> list[str]:
        return [self.name]

    def frame(self, name: str) -> tuple[CameraFrame, float]:
        if name != self.name:
            raise CameraFeedError(f"this feed serves {self.name!r}, not {name!r}")
        try:
            frames = self._align.process(self._pipeline.wait_for_frames(2000))
        except RuntimeError as e:
            raise CameraFeedError(f"the RealSense sent no frame within 2 s: {e}") from None
        depth_raw = np.asanyarray(frames.get_depth_frame().get_data())
        rgb = np.ascontiguousarray(np.asanyarray(frames.get_color_frame().get_data()), np.uint8)
        depth = depth_raw.astype(np.float32) * np.float32(self._depth_scale)
        depth[depth_raw == 0] = np.nan  # the sensor's "no depth here"
        stamp_ms = frames.get_timestamp()
        time_s = float(stamp_ms) / 1000.0 if stamp_ms else time.time()
        frame = CameraFrame(self.name, rgb, depth, None, self.K.copy(), self.T_world_camera)
        return frame, time_s

    def close(self) -> None:
        self._pipeline.stop()
