"""Write camera frames as PNG files people can look at (and depth they can read back)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from mars_skills.observation import CameraFrame, Observation


def depth_to_png16(depth_m: np.ndarray) -> np.ndarray:
    """Depth in millimetres as uint16 (0 = no return): the usual RGB-D file convention."""
    mm = np.nan_to_num(depth_m * 1000.0, nan=0.0, posinf=0.0)
    return np.clip(np.round(mm), 0, 65535).astype(np.uint16)


def depth_preview(depth_m: np.ndarray) -> np.ndarray:
    """Near = bright, far = dark, no return = black; (H, W) uint8."""
    valid = np.isfinite(depth_m)
    if not valid.any():
        return np.zeros(depth_m.shape, np.uint8)
    lo, hi = np.percentile(depth_m[valid], [1, 99])
    scaled = 1.0 - (np.clip(depth_m, lo, hi) - lo) / max(hi - lo, 1e-6)
    return np.where(valid, 40 + 215 * scaled, 0).astype(np.uint8)


def segmentation_preview(seg: np.ndarray) -> np.ndarray:
    """A fixed colour per object id (background black); (H, W, 3) uint8."""
    rng = np.random.default_rng(7)
    palette = rng.integers(60, 256, size=(max(int(seg.max()) + 2, 2), 3), dtype=np.uint8)
    img = palette[np.clip(seg, 0, None)]
    img[seg < 0] = 0
    return img


def write_frame(frame: CameraFrame, out_dir: Path) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    files: list[Path] = []
    if frame.rgb.size:
        files.append(out_dir / f"{frame.name}_rgb.png")
        Image.fromarray(frame.rgb).save(files[-1])
    if frame.depth_m.size:
        files.append(out_dir / f"{frame.name}_depth.png")
        Image.fromarray(depth_preview(frame.depth_m)).save(files[-1])
        files.append(out_dir / f"{frame.name}_depth_mm.png")
        Image.fromarray(depth_to_png16(frame.depth_m)).save(files[-1])
    if frame.segmentation is not None:
        files.append(out_dir / f"{frame.name}_segmentation.png")
        Image.fromarray(segmentation_preview(frame.segmentation)).save(files[-1])
    return files


def write_frame_pngs(obs: Observation, out_dir: Path) -> list[Path]:
    """Every camera's RGB, depth (preview and 16-bit millimetres) and segmentation."""
    files: list[Path] = []
    for frame in obs.frames.values():
        files.extend(write_frame(frame, out_dir))
    return files
