"""`mars bench graph`: time a full scene-graph update per stage, rendering excluded.

Per scene: reset, put the scene in a random pushed/articulated state (seed 0, see
`graph_accuracy.random_state`), render two static 320×240 RGB-D cameras once, then run
`Perception.update` `repeats` times on that observation (after warm-up updates, i.e. a pipeline
streaming at camera rate, with its tracker warm) for each segmenter. The process is pinned to
one CPU core where the OS allows it. Reports the median and 90th percentile of the total and
the median of each stage. Repeating one frame lets perception reuse its exact-input memos
(`scene/memo.py`: fits, boxes, grasps, silhouettes, pair tests), as it does on a still scene
seen by a noise-free camera; `fresh_frames` times the same updates with the memos off, i.e.
what a frame whose every point differs from the last costs (depth noise everywhere).
"""

from __future__ import annotations

import os
import platform
import time
from dataclasses import replace
from typing import Any

import numpy as np

from mars_skills.scene.perception import STAGES, Perception
from mars_skills.scene.segmenters import SEGMENTERS, make_segmenter
from mars_skills.sim.noise import SensorNoise
from mars_skills.sim.scene_loader import builtin_scenes
from mars_skills.sim.world import World

BENCH_CAMERAS = ("front", "side")
WARMUP = 3


def pin_one_core() -> int | None:
    """Restrict this process to one CPU (Linux); returns the CPU or None where unsupported."""
    if not hasattr(os, "sched_setaffinity"):
        return None
    cpu = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})
    return cpu


def time_updates(per: Perception, obs: Any, repeats: int) -> dict[str, Any]:
    """Median/p90 total and per-stage medians (ms) of `repeats` updates on `obs`, the graph's
    size, and (`fresh_frames`) the total and stages again with the memos off."""
    row = _timed(per, obs, repeats)
    cold = Perception(
        per.scene, per.robot, per.T_world_base, per.segmenter, replace(per.config, memo=False)
    )
    fresh = _timed(cold, obs, repeats)
    row["fresh_frames"] = {k: fresh[k] for k in ("total_ms_median", "stages_ms_median")}
    return row


def _timed(per: Perception, obs: Any, repeats: int) -> dict[str, Any]:
    for _ in range(WARMUP):
        per.update(obs)
    totals, stages = [], {s: [] for s in STAGES}  # type: ignore[var-annotated]
    graph = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        graph = per.update(obs)
        totals.append(1000 * (time.perf_counter() - t0))
        for s in STAGES:
            stages[s].append(per.timings_ms.get(s, 0.0))
    return {
        "total_ms_median": float(np.median(totals)),
        "total_ms_p90": float(np.percentile(totals, 90)),
        "stages_ms_median": {s: float(np.median(v)) for s, v in stages.items()},
        "nodes": len(graph.nodes) if graph else 0,
        "relations": len(graph.relations) if graph else 0,
        "points_lifted": int(sum(n.point_count for n in graph.nodes)) if graph else 0,
    }


def run(
    repeats: int = 30,
    scenes: list[str] | None = None,
    segmenters: list[str] | None = None,
    cameras: tuple[str, ...] = BENCH_CAMERAS,
    pin: bool = True,
    noise: str | SensorNoise | None = None,
) -> dict[str, Any]:
    """Benchmark every scene × segmenter on frames with sensor `noise` (a preset name, a
    SensorNoise, or None for each scene file's); JSON-ready."""
    from mars_skills.bench.graph_accuracy import random_state
    from mars_skills.sim.render import Cameras

    cpu = pin_one_core() if pin else None
    results = []
    for scene in scenes or builtin_scenes():
        world = World(scene, noise=noise)
        world.reset(0)
        random_state(world, np.random.default_rng(0))
        cams = Cameras(world)
        try:
            names = [c for c in cameras if c in cams.names]
            t0 = time.perf_counter()
            obs = cams.observe(cameras=names)
            render_ms = 1000 * (time.perf_counter() - t0)
        finally:
            cams.close()
        sizes = [list(f.depth_m.shape[::-1]) for f in obs.frames.values()]
        for name in segmenters or list(SEGMENTERS):
            seg = make_segmenter(
                name, robot=world.robot, T_world_base=world.T_world_base, scene=world.scene
            )
            per = Perception(world.scene, world.robot, world.T_world_base, seg)
            row: dict[str, Any] = {"scene": scene, "robot": world.robot.name, "segmenter": name}
            row["noise"] = world.noise.name
            row |= {"cameras": names, "image_sizes": sizes, "render_ms_excluded": render_ms}
            row |= time_updates(per, obs, repeats)
            results.append(row)
    return {
        "benchmark": "graph",
        "repeats": repeats,
        "pinned_cpu": cpu,
        "cpu": platform.processor() or platform.machine(),
        "numpy": np.__version__,
        "results": results,
    }
