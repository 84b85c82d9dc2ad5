"""Headless RGB-D rendering of a World's cameras: RGB, metric depth, object-id segmentation.

Rendering uses MuJoCo's offscreen OpenGL context. With no display the package selects EGL
(`MUJOCO_GL=egl`, software Mesa on a laptop without GPU) unless the user set MUJOCO_GL already
(`mars_skills/__init__.py` sets it before MuJoCo is first imported).
Frames are deterministic: the same state gives the same pixels.

With the world's sensor noise (`World.noise`, `mars_skills.sim.noise`) depth and colour get
noise and holes, and each frame's `T_world_camera` is the camera's nominal (calibrated) pose,
not the true one it was rendered from. The noise of a frame is drawn from the reset seed, the
camera, the image kind and the physics step: the same seed and step give the same frame, and
rendering twice in one step gives the same noise (one exposure per step).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Literal

import mujoco
import numpy as np

from mars_skills.errors import MarsError, UnknownNameError
from mars_skills.observation import BACKGROUND, CameraFrame, Observation
from mars_skills.sim.framebuffer import Framebuffer
from mars_skills.sim.noise import noise_rng, noisy_depth, noisy_rgb
from mars_skills.sim.world import World

WRIST = "wrist"
WRIST_SIZE = (160, 120)  # (width, height) of the wrist camera by default
_WRIST_MJ = "robot/wrist_camera"
_OPENCV_FROM_MJ = np.diag([1.0, -1.0, -1.0])  # MuJoCo camera axes (y up, looks -z) -> OpenCV
Mode = Literal["rgb", "depth", "segmentation"]
MODES: tuple[Mode, ...] = ("rgb", "depth", "segmentation")
_STREAM_FRAMES = 3  # noise stream of rendered frames (`noise_rng`)


def intrinsics(fovy_deg: float, width: int, height: int) -> np.ndarray:
    """Pinhole K (3, 3) of a MuJoCo camera with vertical field of view `fovy_deg`."""
    f = 0.5 * height / math.tan(math.radians(fovy_deg) / 2.0)
    return np.array([[f, 0.0, width / 2.0], [0.0, f, height / 2.0], [0.0, 0.0, 1.0]])


class Cameras:
    """Renders the scene's static cameras and the wrist camera of one World.

    `wrist_size` is (width, height) of the wrist camera. Rendering opens a GL context per frame
    size; release them with `close()` or by using the object as a context manager
    (`with Cameras(world) as cams: ...`). Nothing is released from `__del__`: at interpreter
    exit the GL library may be gone before the object.
    """

    def __init__(self, world: World, wrist_size: tuple[int, int] = WRIST_SIZE) -> None:
        self.world = world
        m = world.model
        self._specs: dict[str, tuple[int, int, int]] = {}  # name -> (mj camera id, width, height)
        for cam in world.scene.cameras:
            cid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, cam.name)
            self._specs[cam.name] = (cid, cam.width, cam.height)
        wid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, _WRIST_MJ)
        if wid >= 0:
            self._specs[WRIST] = (wid, *wrist_size)
        self._renderers: dict[tuple[int, int], Framebuffer] = {}
        labels = {i: n for i, n in enumerate(world.object_names)}
        labels[world.robot_index] = "robot"
        self.labels = labels
        # geom id -> segmentation id; the floor (-2) and unnamed geoms are background
        self._seg_lut = np.where(world.geom_object >= 0, world.geom_object, BACKGROUND).astype(
            np.int32
        )

    @property
    def names(self) -> list[str]:
        return list(self._specs)

    def _framebuffer(self, width: int, height: int) -> Framebuffer:
        key = (width, height)
        if key not in self._renderers:
            try:
                self._renderers[key] = Framebuffer(self.world.model, width, height)
            except Exception as e:  # no GL at all: say how to get it
                raise MarsError(
                    f"cannot open an OpenGL context for rendering ({e}); without a display set "
                    "MUJOCO_GL=egl before mujoco is first imported (importing mars_skills first "
                    "does it), install EGL (Debian: apt-get install libegl1 libgl1-mesa-dri), "
                    "or use MUJOCO_GL=osmesa"
                ) from None
        return self._renderers[key]

    def open(self, cameras: Iterable[str]) -> None:
        """Create the render contexts of `cameras` now (tens of ms each) rather than on the
        first frame."""
        for name in cameras:
            if name not in self._specs:
                raise UnknownNameError("camera", name, self._specs)
            _, width, height = self._specs[name]
            self._framebuffer(width, height)

    def render(self, camera: str, modes: Iterable[Mode] = MODES) -> CameraFrame:
        """Render one camera. Modes not asked for come back as empty arrays (or None)."""
        if camera not in self._specs:
            raise UnknownNameError("camera", camera, self._specs)
        modes = set(modes)
        bad = modes - set(MODES)
        if bad:
            raise UnknownNameError("camera mode", sorted(bad)[0], MODES)
        cid, width, height = self._specs[camera]
        m, d = self.world.model, self.world.data
        fb = self._framebuffer(width, height)
        want_geo = "depth" in modes or "segmentation" in modes
        rgb, depth, geom_ids = fb.render(d, cid, "rgb" in modes, want_geo)
        seg = None
        if geom_ids is not None and depth is not None:
            is_geom = geom_ids >= 0
            depth[~is_geom] = np.nan  # nothing there: a depth camera reports no return
            seg = np.where(is_geom, self._seg_lut[np.clip(geom_ids, 0, None)], BACKGROUND)
            seg = seg.astype(np.int32)
        noise = self.world.noise
        if noise.is_exact:
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = d.cam_xmat[cid].reshape(3, 3), d.cam_xpos[cid]
        else:
            T = self.world.T_world_camera_nominal(cid)
            if not noise.images_exact:
                step = round(self.world.time_s / self.world.timestep_s)
                if rgb is not None:
                    rgb = noisy_rgb(
                        rgb, noise, noise_rng(self.world.seed, _STREAM_FRAMES, cid, 0, step)
                    )
                if depth is not None and "depth" in modes:
                    rng = noise_rng(self.world.seed, _STREAM_FRAMES, cid, 1, step)
                    depth = noisy_depth(depth, noise, rng)
        T[:3, :3] = T[:3, :3] @ _OPENCV_FROM_MJ
        K = intrinsics(float(m.cam_fovy[cid]), width, height)
        return CameraFrame(
            name=camera,
            rgb=rgb if rgb is not None else np.zeros((0, 0, 3), np.uint8),
            depth_m=depth
            if "depth" in modes and depth is not None
            else np.zeros((0, 0), np.float32),
            segmentation=seg if "segmentation" in modes else None,
            K=K,
            T_world_camera=T,
        )

    def observe(
        self, cameras: Iterable[str] | None = None, modes: Iterable[Mode] = MODES
    ) -> Observation:
        """Render the given cameras (default: all) and read proprioception."""
        names = list(self._specs) if cameras is None else list(cameras)
        modes = tuple(modes)
        frames = {n: self.render(n, modes) for n in names}
        return Observation(
            time_s=self.world.time_s,
            frames=frames,
            proprio=self.world.proprioception(),
            labels=dict(self.labels),
        )

    def close(self) -> None:
        """Release every GL context (safe to call twice)."""
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()

    def __enter__(self) -> Cameras:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
