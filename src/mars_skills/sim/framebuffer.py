"""One offscreen OpenGL framebuffer that renders a MuJoCo camera into RGB, depth and geom ids.

Two render passes per frame at most: a normal one for RGB, and one in MuJoCo's segmentation
mode whose colour buffer encodes each pixel's geom and whose depth buffer is read in the same
call (MuJoCo's own `Renderer` needs a third pass for depth). Public MuJoCo API only.

No multisampling: MSAA would blend the id colours of neighbouring geoms at every edge (ids that
belong to neither) and, in software GL, it doubles the cost of a colour pass (13 → 6 ms for
320 × 240 on one core). The model's `visual/quality/offsamples` is ignored here.
"""

from __future__ import annotations

import os
from typing import Any

import mujoco
import numpy as np


def one_render_thread() -> None:
    """Use one thread for software rendering in this process (Mesa llvmpipe starts one per
    core by default). Call before the first render context is made — e.g. as the initializer
    of a process pool, whose workers would otherwise contend for every core while rendering."""
    os.environ.setdefault("LP_NUM_THREADS", "1")


class Framebuffer:
    """Offscreen rendering of `model` at width × height pixels (GL context per instance)."""

    def __init__(self, model: mujoco.MjModel, width: int, height: int) -> None:
        from mujoco import gl_context

        if gl_context.GLContext is None:
            raise RuntimeError("no OpenGL back end: MUJOCO_GL names none that loaded")
        self.model, self.width, self.height = model, width, height
        self._gl: Any = gl_context.GLContext(width, height)
        self._gl.make_current()
        samples = model.vis.quality.offsamples
        model.vis.quality.offsamples = 0  # read when the context is made; restored below
        try:
            self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
        finally:
            model.vis.quality.offsamples = samples
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._con)
        self._con.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self._scene = mujoco.MjvScene(model=model, maxgeom=4 * model.ngeom + 100)
        self._option = mujoco.MjvOption()
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._rgb = np.empty((height, width, 3), np.uint8)
        self._seg = np.empty((height, width, 3), np.uint8)
        self._depth = np.empty((height, width), np.float32)
        extent = model.stat.extent
        near = np.float32(model.vis.map.znear * extent)
        far = np.float32(model.vis.map.zfar * extent)
        # OpenGL's perspective depth mapping in reversed-Z mode, undone per pixel below
        c = -(far + near) / (far - near)
        d = -(np.float32(2) * far * near) / (far - near)
        self._c, self._d = (
            float(np.float32(-0.5) * c - np.float32(0.5)),
            float(np.float32(-0.5) * d),
        )

    def render(
        self, data: mujoco.MjData, camera_id: int, rgb: bool, depth_and_ids: bool
    ) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
        """(rgb (H, W, 3) uint8, depth (H, W) float32 metres, geom id (H, W) int32 or −1)."""
        self._camera.fixedcamid = camera_id
        mujoco.mjv_updateScene(
            self.model,
            data,
            self._option,
            None,
            self._camera,
            mujoco.mjtCatBit.mjCAT_ALL.value,
            self._scene,
        )
        self._gl.make_current()
        flags = self._scene.flags
        out_rgb = out_depth = out_ids = None
        if rgb:
            flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = False
            flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = False
            mujoco.mjr_render(self._rect, self._scene, self._con)
            mujoco.mjr_readPixels(self._rgb, None, self._rect, self._con)
            out_rgb = self._rgb[::-1].copy()  # GL rows run bottom-up
        if depth_and_ids:
            flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = True
            flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = True
            mujoco.mjr_render(self._rect, self._scene, self._con)
            mujoco.mjr_readPixels(self._seg, self._depth, self._rect, self._con)
            flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = False
            flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = False
            z = self._depth[::-1].astype(np.float64)
            out_depth = (self._d / (z + self._c)).astype(np.float32)
            s = self._seg[::-1].astype(np.int32)
            segid = s[..., 0] + (s[..., 1] << 8) + (s[..., 2] << 16)  # 0 = background
            n = self._scene.ngeom
            lut = np.full(n + 2, -1, np.int32)
            for g in self._scene.geoms[:n]:
                if g.segid >= 0 and g.objtype == mujoco.mjtObj.mjOBJ_GEOM:
                    lut[g.segid + 1] = g.objid
            out_ids = lut[np.clip(segid, 0, n + 1)]
        return out_rgb, out_depth, out_ids

    def close(self) -> None:
        if self._gl is not None:
            self._con.free()
            self._gl.free()
            self._gl = None
