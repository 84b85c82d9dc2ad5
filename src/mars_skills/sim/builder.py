"""Compile a scene file and a robot into one MuJoCo model (through `mujoco.MjSpec`).

Naming in the compiled model: object bodies carry the object's name; a free object's joint is
`<name>/free`, a jointed object's joint `<name>/joint`, geoms `<name>/g<i>`; the floor geom is
`floor`; static cameras keep their scene names; everything of the arm starts with `robot/`
(see `mars_skills.robots`). In vacuum weld mode, one inactive weld `robot/vacuum_weld/<name>`
per free object lets the world attach exactly the object under the suction cup.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from mars_skills.robots import RobotSpec, add_robot
from mars_skills.sim.scene_spec import CameraSpec, GeomSpec, ObjectSpec, SceneSpec
from mars_skills.types import VacuumMode

_SHAPES = {
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
}


def quat_from_euler_deg(euler_deg: tuple[float, float, float]) -> np.ndarray:
    """Extrinsic x-y-z Euler angles in degrees -> quaternion (w, x, y, z)."""
    x, y, z, w = Rotation.from_euler("xyz", euler_deg, degrees=True).as_quat()
    return np.array([w, x, y, z])


def geom_volume_m3(g: GeomSpec) -> float:
    s = g.size
    if g.shape == "box":
        return 8.0 * s[0] * s[1] * s[2]
    if g.shape == "sphere":
        return 4.0 / 3.0 * math.pi * s[0] ** 3
    if g.shape == "cylinder":
        return math.pi * s[0] ** 2 * 2.0 * s[1]
    return math.pi * s[0] ** 2 * 2.0 * s[1] + 4.0 / 3.0 * math.pi * s[0] ** 3


def camera_xyaxes(cam: CameraSpec) -> list[float]:
    """MuJoCo camera axes (x right, y up; the camera looks along its -z) for a look-at camera."""
    forward = np.subtract(cam.target, cam.pos)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, cam.up)
    if np.linalg.norm(right) < 1e-9:
        raise ValueError(f"camera {cam.name!r}: 'up' is parallel to the viewing direction")
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return [*right.tolist(), *up.tolist()]


def _add_object(spec: mujoco.MjSpec, parent: mujoco.MjsBody, obj: ObjectSpec) -> None:
    body = parent.add_body(
        name=obj.name, pos=list(obj.pos), quat=list(quat_from_euler_deg(obj.euler_deg))
    )
    if obj.free:
        body.add_freejoint(name=f"{obj.name}/free")
    if obj.joint is not None:
        j = obj.joint
        hinge = j.type == "hinge"
        # the scene file gives hinge angles in degrees; MjSpec reads angles in degrees too
        # unless its compiler says radians, and stores them in radians after compiling
        scale = (1.0 if spec.compiler.degree else math.pi / 180.0) if hinge else 1.0
        body.add_joint(
            name=f"{obj.name}/joint",
            type=mujoco.mjtJoint.mjJNT_HINGE if hinge else mujoco.mjtJoint.mjJNT_SLIDE,
            axis=list(j.axis),
            range=[j.range[0] * scale, j.range[1] * scale],
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            damping=j.damping,
            frictionloss=j.frictionloss,
            stiffness=j.stiffness,
            springref=j.spring_ref * scale,
            armature=j.armature,
            # dry friction held by a stiff constraint: a part under a load below its friction
            # (a lever on a slope) stays put instead of creeping (the defaults crept ~9 mm/s)
            solref_friction=[2 * spec.option.timestep, 1.0],
            solimp_friction=[0.99, 0.999, 0.001, 0.5, 2.0],
        )
    solid = [g for g in obj.geoms if g.collide]
    volume = sum(geom_volume_m3(g) for g in solid)
    density = (obj.mass / volume) if (obj.mass is not None and volume > 0) else 1000.0
    for i, g in enumerate(obj.geoms):
        body.add_geom(
            name=f"{obj.name}/g{i}",
            type=_SHAPES[g.shape],
            size=[*g.size, *([0.0] * (3 - len(g.size)))],
            pos=list(g.pos),
            quat=list(quat_from_euler_deg(g.euler_deg)),
            rgba=list(g.rgba or obj.rgba),
            friction=[g.friction if g.friction is not None else obj.friction, 0.005, 0.0001],
            contype=1 if g.collide else 0,
            conaffinity=1 if g.collide else 0,
            density=density if g.collide else 0.0,
            group=0 if g.collide else 1,
        )


def build_spec(scene: SceneSpec, robot: RobotSpec, vacuum_mode: VacuumMode) -> mujoco.MjSpec:
    """Assemble the MjSpec of `scene` with `robot` at the scene's placement for it."""
    spec = mujoco.MjSpec()
    spec.modelname = f"{scene.name}-{robot.name}"
    spec.option.timestep = scene.timestep_s
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    if scene.sleep:  # the arm has motors, so it never sleeps; resting objects and parts do
        spec.option.enableflags |= int(mujoco.mjtEnableBit.mjENBL_SLEEP)
    width = max([c.width for c in scene.cameras] + [640])
    height = max([c.height for c in scene.cameras] + [480])
    spec.visual.global_.offwidth = width
    spec.visual.global_.offheight = height
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.5, 0.5, 0.5]
    world = spec.worldbody
    world.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[4.0, 4.0, 0.05],
        rgba=[0.82, 0.82, 0.80, 1.0],
    )
    world.add_light(name="key", pos=[0.5, -1.0, 3.0], dir=[-0.15, 0.3, -1.0], castshadow=False)
    bodies: dict[str, mujoco.MjsBody] = {}
    for obj in scene.objects:
        _add_object(spec, bodies[obj.parent] if obj.parent else world, obj)
        bodies[obj.name] = spec.body(obj.name)
    for cam in scene.cameras:
        world.add_camera(
            name=cam.name, pos=list(cam.pos), xyaxes=camera_xyaxes(cam), fovy=cam.fovy_deg
        )
    place = scene.robot.placement(robot.name)
    yaw = math.radians(place.yaw_deg)
    add_robot(
        spec,
        robot,
        base_pos_m=place.pos,
        base_quat_wxyz=(math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)),
        vacuum_mode=vacuum_mode,
    )
    if robot.gripper == "vacuum" and vacuum_mode == "weld":
        for obj in scene.objects:
            if obj.free:
                spec.add_equality(
                    name=f"robot/vacuum_weld/{obj.name}",
                    type=mujoco.mjtEq.mjEQ_WELD,
                    objtype=mujoco.mjtObj.mjOBJ_BODY,
                    name1="robot/suction_cup",
                    name2=obj.name,
                    active=False,
                )
    return spec
