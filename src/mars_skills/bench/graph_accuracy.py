"""`mars bench graph-accuracy`: perceived vs truth scene graphs over many random scene states.

Each seed resets the scene, then `random_state` drives the real arm (joint-hold targets from a
small IK, physics stepped) so it sweeps through objects, sometimes leaves an object in the
gripper, and puts drawers, doors, buttons and lights in random states. The scene's static
cameras are rendered and perception's graph is scored against the truth graph (scoring
only): over all objects, and over the objects some camera sees with at least the pipeline's
`min_points` pixels (a hidden object cannot be perceived). Everything random comes from the
seed. `noise` picks the sensor noise (`mars_skills.sim.noise`; None: the scene file's).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from mars_skills.observation import Observation
from mars_skills.robots import tcp_pose
from mars_skills.scene.graph import RobotSummary
from mars_skills.scene.metrics import GraphScore, score, summarize
from mars_skills.scene.perception import Perception
from mars_skills.scene.segmenters import make_segmenter
from mars_skills.scene.truth import truth_graph
from mars_skills.sim.noise import SensorNoise
from mars_skills.sim.world import World

SETTLE_STEPS = 250
MOVE_STEPS = 350


@dataclass(frozen=True)
class StateLog:
    """What `random_state` did (for reading benchmark output)."""

    pushes: int
    held: str | None
    moved_m: float


def ik_position(
    world: World, p_world_m: np.ndarray, q0: np.ndarray, iters: int = 80
) -> np.ndarray | None:
    """Joint angles (6,) putting the TCP at `p_world_m` (3,) with the tool pointing down
    (damped least squares on the DH model); None when it does not converge to 5 mm."""
    robot = world.robot
    T_wb = world.T_world_base
    lo, hi = np.array(robot.q_min_rad), np.array(robot.q_max_rad)
    down = np.array([0.0, 0.0, -1.0])

    def err(q: np.ndarray) -> np.ndarray:
        T = T_wb @ tcp_pose(robot, list(q))
        return np.r_[p_world_m - T[:3, 3], 0.3 * np.cross(T[:3, 2], down)]

    q = np.array(q0, dtype=float)
    for _ in range(iters):
        e = err(q)
        if np.linalg.norm(e[:3]) < 0.002 and np.linalg.norm(e[3:]) < 0.01:
            break
        J = np.empty((6, 6))
        for j in range(6):
            dq = np.zeros(6)
            dq[j] = 1e-5
            J[:, j] = (e - err(q + dq)) / 1e-5
        q = np.clip(q + J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(6), e), lo, hi)
    return q if np.linalg.norm(err(q)[:3]) < 0.005 else None


def _move(world: World, targets: list[np.ndarray]) -> None:
    q = world.joint_positions()
    for p in targets:
        q_next = ik_position(world, p, q)
        if q_next is None:
            return
        world.hold_joints(q_next)
        world.step(MOVE_STEPS)
        q = q_next


def push(world: World, name: str, rng: np.random.Generator) -> None:
    """Sweep the TCP through object `name` from a random side, 8 cm past it, then lift."""
    p, _ = world.object_pose(name)
    lo, hi = world.snapshot().objects[name].aabb_min_m, world.snapshot().objects[name].aabb_max_m
    z = float(lo[2] + 0.4 * (hi[2] - lo[2])) + 0.01
    ang = rng.uniform(0, 2 * np.pi)
    d = np.array([np.cos(ang), np.sin(ang), 0.0])
    start = np.array([p[0], p[1], z]) - 0.12 * d
    end = np.array([p[0], p[1], z]) + 0.08 * d
    up = np.array([0.0, 0.0, 0.15])
    _move(world, [start + up, start, end, end + up])


def hold_object(world: World, name: str) -> bool:
    """Put object `name` in the gripper at the arm's current pose and close on it."""
    p_tcp, R = world.tcp_pose()
    lo, hi = world.snapshot().objects[name].aabb_min_m, world.snapshot().objects[name].aabb_max_m
    half_h = float(hi[2] - lo[2]) / 2
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    q = np.array([w, x, y, z])
    if world.robot.gripper == "vacuum":
        world.set_object_pose(name, p_tcp + R[:, 2] * (half_h + 0.0005), q)
        world.set_vacuum(True)
    else:  # the fingers close in ~0.1 s: keep the object in place until they reach it
        world.set_gripper_opening(0.0)
        for _ in range(100):
            world.set_object_pose(name, p_tcp, q)
            world.step(1)
    world.step(SETTLE_STEPS)
    return world.gripper_state().holding


def random_state(world: World, rng: np.random.Generator, articulate: bool = True) -> StateLog:
    """Random pushes (0-2), sometimes (1 in 4) an object left in the gripper, random joint
    values and lights; the world settles before the button is set last (its spring would
    return it). The arm stays where it ended."""
    snap0 = world.snapshot()
    free = [o.name for o in world.scene.objects if o.free]
    if articulate:
        for ind in world.scene.indicators:
            world.set_indicator(ind.name, bool(rng.integers(2)))
        for o in world.scene.objects:
            if o.joint is not None and o.label != "button" and o.name != "switch":
                lo, hi = o.joint.range
                world.set_articulation(o.name, float(rng.uniform(lo, hi)))
    n_push = int(rng.integers(3))
    for _ in range(n_push):
        push(world, free[int(rng.integers(len(free)))], rng)
    held = None
    if rng.random() < 0.25:
        p_tcp, _ = world.tcp_pose()
        target = p_tcp + np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), -0.1])
        _move(world, [target])
        cand = [n for n in free if "block" in n or n == "cube"]
        name = cand[int(rng.integers(len(cand)))] if cand else None
        if name is not None and hold_object(world, name):
            held = name
    world.step(SETTLE_STEPS)
    if articulate:
        for o in world.scene.objects:
            if o.joint is not None and o.label == "button":
                world.set_articulation(o.name, float(rng.uniform(*o.joint.range)))
    snap1 = world.snapshot()
    moved = max(
        (float(np.linalg.norm(snap1.objects[n].pos_m - snap0.objects[n].pos_m)) for n in free),
        default=0.0,
    )
    return StateLog(n_push, held, moved)


def visible_objects(obs: Observation, min_pixels: int) -> set[str]:
    """Objects with at least `min_pixels` pixels in some camera's segmentation (scoring)."""
    counts: dict[str, int] = {}
    for frame in obs.frames.values():
        if frame.segmentation is None:
            continue
        ids, n = np.unique(frame.segmentation, return_counts=True)
        for i, k in zip(ids, n, strict=True):
            name = obs.labels.get(int(i))
            if name is not None:
                counts[name] = max(counts.get(name, 0), int(k))
    return {name for name, k in counts.items() if k >= min_pixels}


def run_scene(
    scene: str,
    seeds: int,
    segmenter: str = "sim",
    robot: str | None = None,
    articulate: bool = True,
    first_seed: int = 0,
    noise: str | SensorNoise | None = None,
) -> dict[str, Any]:
    """Score `seeds` random states of `scene` under sensor `noise` (a preset name, a
    SensorNoise, or None for the scene file's); JSON-ready summary with a few error lines."""
    from mars_skills.sim.render import Cameras

    world = World(scene, robot=robot, noise=noise)
    cams = Cameras(world)
    static = [c.name for c in world.scene.cameras]
    T_wb = world.T_world_base
    seg = make_segmenter(segmenter, robot=world.robot, T_world_base=T_wb, scene=world.scene)
    per = Perception(world.scene, world.robot, T_wb, seg)
    free = [o.name for o in world.scene.objects if o.free]
    all_s: list[GraphScore] = []
    vis_s: list[GraphScore] = []
    errors: list[str] = []
    logs = []
    t_update = []
    try:
        for seed in range(first_seed, first_seed + seeds):
            world.reset(seed)
            log = random_state(world, np.random.default_rng(seed), articulate)
            logs.append(log)
            obs = cams.observe(cameras=static)
            per.reset()
            t0 = time.perf_counter()
            graph = per.update(obs)
            t_update.append(time.perf_counter() - t0)
            robot_now = RobotSummary.of(world.robot.name, obs.proprio)
            truth = truth_graph(world.snapshot(), per.map, robot_now)
            all_s.append(score(graph, truth, free))
            s = score(graph, truth, free, only=visible_objects(obs, per.config.min_points))
            vis_s.append(s)
            errors.extend(f"seed {seed}: {e}" for e in s.errors)
    finally:
        cams.close()
    return {
        "scene": scene,
        "robot": world.robot.name,
        "segmenter": segmenter,
        "noise": world.noise.name,
        "seeds": seeds,
        "cameras": static,
        "pushes": int(sum(g.pushes for g in logs)),
        "held": int(sum(g.held is not None for g in logs)),
        "update_ms_median": 1000 * float(np.median(t_update)),
        "visible_objects": summarize(vis_s),
        "all_objects": summarize(all_s),
        "errors": errors[:40],
        "error_count": len(errors),
    }


def run(
    scenes: list[str],
    seeds: int = 50,
    segmenter: str = "sim",
    robot: str | None = None,
    articulate: bool = True,
    noise: str | SensorNoise | None = None,
) -> dict[str, Any]:
    """`run_scene` for each scene under sensor `noise`; JSON-ready."""
    return {
        "benchmark": "graph-accuracy",
        "results": [run_scene(s, seeds, segmenter, robot, articulate, noise=noise) for s in scenes],
    }
