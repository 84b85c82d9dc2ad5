"""`mars bench sim`: physics steps per second, real-time factor, and render time per frame."""

from __future__ import annotations

import time
from typing import Any

import mujoco
import numpy as np

from mars_skills.robots import ROBOTS
from mars_skills.sim.scene_loader import builtin_scenes
from mars_skills.sim.world import World


def _physics(world: World, sim_seconds: float) -> dict[str, float]:
    """Raw `mj_step` with the arm's torques fixed: the physics engine alone."""
    world.reset(0)
    n = max(1, int(sim_seconds / world.timestep_s))
    world.step(1)  # one step with the hold law so the torques are meaningful
    t0 = time.perf_counter()
    mujoco.mj_step(world.model, world.data, nstep=n)
    wall = time.perf_counter() - t0
    return {"steps_per_s": n / wall, "real_time_factor": n * world.timestep_s / wall}


def physics_real_time_factor(
    scene: str = "calvin", robot: str = "ur10e", sim_seconds: float = 2.0
) -> float:
    """This machine's speed right now: the physics-only real-time factor of one scene. Other
    benchmarks print it beside their timings, which on a shared or throttled machine can
    vary by tens of percent between runs."""
    return _physics(World(scene, robot=robot), sim_seconds)["real_time_factor"]


def _world_step(world: World, sim_seconds: float) -> dict[str, float]:
    """`World.step`: physics plus the joint-hold law and indicator logic in Python."""
    world.reset(0)
    n = max(1, int(sim_seconds / world.timestep_s))
    t0 = time.perf_counter()
    world.step(n)
    wall = time.perf_counter() - t0
    return {"steps_per_s": n / wall, "real_time_factor": n * world.timestep_s / wall}


def _render(world: World, frames: int) -> dict[str, dict[str, float]]:
    from mars_skills.sim.render import MODES, Cameras

    world.reset(0)
    cams = Cameras(world)
    out: dict[str, dict[str, float]] = {}
    try:
        for name in cams.names:
            cams.render(name)  # warm up: the first frame allocates buffers
            per_mode: dict[str, float] = {}
            for mode in MODES:
                t0 = time.perf_counter()
                for _ in range(frames):
                    cams.render(name, (mode,))
                per_mode[f"{mode}_ms"] = 1000 * (time.perf_counter() - t0) / frames
            t0 = time.perf_counter()
            for _ in range(frames):
                cams.render(name)
            per_mode["rgbd_seg_ms"] = 1000 * (time.perf_counter() - t0) / frames
            _, w, h = cams._specs[name]
            per_mode["width"], per_mode["height"] = w, h
            out[name] = per_mode
    finally:
        cams.close()
    return out


def run(
    sim_seconds: float = 5.0,
    frames: int = 20,
    render: bool = True,
    scenes: list[str] | None = None,
    robots: list[str] | None = None,
) -> dict[str, Any]:
    """Benchmark every scene × robot; returns a JSON-ready dict."""
    results: list[dict[str, Any]] = []
    for scene in scenes or builtin_scenes():
        for robot in robots or list(ROBOTS):
            world = World(scene, robot=robot)
            row: dict[str, Any] = {
                "scene": scene,
                "robot": robot,
                "timestep_s": world.timestep_s,
                "nbody": world.model.nbody,
                "ngeom": world.model.ngeom,
                "nv": world.model.nv,
                "physics_only": _physics(world, sim_seconds),
                "world_step": _world_step(world, sim_seconds),
            }
            if render:
                row["render"] = _render(world, frames)
            results.append(row)
    return {
        "benchmark": "sim",
        "sim_seconds": sim_seconds,
        "threads": 1,
        "numpy": np.__version__,
        "mujoco": mujoco.__version__,
        "results": results,
    }
