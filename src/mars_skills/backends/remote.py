"""The MARS loop's `Backend` reached only over links: an arm over CRI, RGB-D cameras over the
camera link, episodes and scoring over the lab extension of the camera link — or, in a real
lab without one, a person who resets the scene when asked.

This process holds no simulator: it knows the scene only from the scene file's declarations
(sent by the lab's `HELLO`, or a file given with `--scene`), perceives with the id-free
`geometric` segmenter from the frames it receives, and reads the arm's state from STATUS.
`mars_skills.sim.world` is never instantiated here (a test asserts it).

URLs: `cri://HOST:PORT` for the arm (the ReBeL: 192.168.3.11:3920; `mars lab serve`: 3921),
`tcp://HOST:PORT` for the cameras (`mars lab serve`: 8765). A UR arm over RTDE would be one
more `Arm` beside `CRIArm`, picked here by its URL scheme.
"""

from __future__ import annotations

import contextlib
import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from urllib.parse import urlsplit

import numpy as np

from mars_skills.backends.camera_link import CameraClient
from mars_skills.backends.cri.client import CRIClient
from mars_skills.backends.cri.joints import q_rad_to_cri_deg
from mars_skills.backends.cri_arm import CRIArm
from mars_skills.control.executor import Executor, ExecutorConfig
from mars_skills.control.report import ExecutionReport, step_succeeded
from mars_skills.control.scene_view import SceneView, view_of
from mars_skills.errors import LinkLost, MarsError
from mars_skills.observation import Observation
from mars_skills.robots import RobotSpec, get_robot
from mars_skills.scene.graph import SceneGraph
from mars_skills.scene.perception import Perception
from mars_skills.scene.segmenters import make_segmenter
from mars_skills.sensing import Sensing
from mars_skills.sim.scene_spec import SceneSpec
from mars_skills.sim.tasks.task import Task
from mars_skills.skill import Plan, Skill

HOME_SPEED_PCT = 30.0
"""`CMD Move Joint` speed (% of the joint maximum) of the way home after a failed attempt."""
RECONNECT_S = 10.0
"""How long a reset keeps trying to reach a controller whose link went down."""


@dataclass(frozen=True)
class Address:
    """A parsed `scheme://host:port`."""

    scheme: str
    host: str
    port: int

    @classmethod
    def parse(cls, url: str, scheme: str, what: str) -> Address:
        """One-line MarsError naming `what` (`--backend`, `--camera`) and the expected form."""
        parts = urlsplit(url)
        try:
            port = parts.port
        except ValueError:
            port = None
        if parts.scheme != scheme or not parts.hostname or port is None:
            raise MarsError(
                f"{what} {url!r}: write {scheme}://HOST:PORT, e.g. {scheme}://127.0.0.1:"
                f"{3921 if scheme == 'cri' else 8765}"
            )
        return cls(scheme, parts.hostname, port)


def ask_a_person(seed: int, task: str | None) -> None:
    """The real lab's reset: say what to set up and wait for Enter on the terminal."""
    if not sys.stdin.isatty():
        raise MarsError(
            "this lab cannot reset itself (its camera server has no LAB extension) and no one "
            "is at the terminal to do it; run interactively, or serve the lab with `mars lab serve`"
        )
    what = f" for task {task}" if task else ""
    print(f"reset the scene{what} (trial seed {seed}), then press Enter", file=sys.stderr)
    input()


class RemoteBackend:
    """A `Backend` over `arm` (`cri://…`) and `camera` (`tcp://…`) URLs for `robot`.

    `scene`: the scene file's declarations; None asks the lab (`LAB HELLO`). `task` (with
    `overrides`, `mars run --set` values) is the start a lab applies after every reset.
    `ask` resets the scene where the camera server has no lab extension (default: ask a
    person on the terminal). Raises MarsError for a bad URL or an unreachable link.
    """

    def __init__(
        self,
        arm: str,
        camera: str,
        robot: str | RobotSpec,
        scene: SceneSpec | None = None,
        *,
        executor: ExecutorConfig | None = None,
        ask: Callable[[int, str | None], None] = ask_a_person,
    ) -> None:
        self._arm_at = Address.parse(arm, "cri", "--backend")
        cam_at = Address.parse(camera, "tcp", "--camera")
        self._robot = get_robot(robot) if isinstance(robot, str) else robot
        self.camera = CameraClient(cam_at.host, cam_at.port, timeout_s=5.0)
        self.client = CRIClient(self._arm_at.host, self._arm_at.port, alive_rate_hz=50.0)
        try:
            self._open(scene, camera, executor)
        except BaseException:
            self.close()
            raise
        self.ask = ask
        self.start_task: str | None = None
        self.overrides: dict[str, float | bool] = {}

    # ------------------------------------------------------------------ the Backend protocol
    @property
    def scene(self) -> SceneSpec:
        return self._scene

    @property
    def robot(self) -> RobotSpec:
        return self._robot

    @property
    def sensing(self) -> Sensing:
        return self._sensing

    def set_start(self, task: Task, overrides: dict[str, float | bool] | None = None) -> None:
        """The lab applies `task`'s declared start (and `overrides`) after every reset."""
        self.start_task, self.overrides = task.name, dict(overrides or {})

    def reset(self, seed: int) -> None:
        """Reconnect if the link went down, have the scene reset (the lab on request, else a
        person), re-enable the arm, and forget what was perceived. LinkLost when the arm
        cannot be reached again within RECONNECT_S."""
        if self.client.link.state != "connected" or self.client.active is not True:
            self._reconnect()
        if self.has_lab:
            request = {"seed": seed, "task": self.start_task, "set": self.overrides}
            self.camera.lab(f"RESET {json.dumps(request)}")
        else:
            self.ask(seed, self.start_task)
        self._enable()
        self.perception.reset()

    def mark_start(self) -> None:
        if self.has_lab:
            self.camera.lab("MARK")

    def task_done(self, task: Task) -> bool:
        """The lab's score of `task` (simulator ground truth, for evaluation only)."""
        if not self.has_lab:
            raise MarsError("this lab scores no tasks (no LAB extension); run without --task")
        answer = self.camera.lab(f"SCORE {task.name}") or {}
        return bool(answer.get("done"))

    def observe(self) -> Observation:
        frames = self.camera.frames(self.camera_names)
        proprio = self.arm.proprioception()
        return Observation(time_s=self.arm.time_s, frames=frames, proprio=proprio)

    def graph(self, colour: bool = True) -> SceneGraph:
        return self.perception.update(self.observe())

    def view(self, colour: bool = True) -> SceneView:
        return view_of(self.graph(colour))

    def image(self) -> np.ndarray:
        return self.camera.frame(self.camera_names[0])[0].rgb

    def run(self, doc: Skill | Plan) -> list[ExecutionReport]:
        steps = doc.steps if isinstance(doc, Plan) else (doc,)
        reports: list[ExecutionReport] = []
        for skill in steps:
            report = self.executor.run(skill)
            reports.append(report)
            if not step_succeeded(skill, report):
                break
        return reports

    def home(self) -> bool:
        """`CMD Move Joint` to the robot's home posture; True once there. LinkLost when the
        link is down (the trial cannot go on)."""
        self.arm.stop()
        self.arm.set_gripper_closed(False)
        result = self.client.move_joint(q_rad_to_cri_deg(self._robot.q_home_rad), HOME_SPEED_PCT)
        if result.status == "link_lost":
            raise LinkLost(f"going home: {result.reason}")
        if not result.ok:
            return False
        end = self.client.wait_exec_end(60.0)
        if end.status == "link_lost":
            raise LinkLost(f"going home: {end.reason}")
        return end.status == "done"

    def settle(self, seconds: float) -> None:
        """Let `seconds` of real time pass with the arm held (nothing to do if the link is
        down: the controller holds it)."""
        with contextlib.suppress(LinkLost):
            self.arm.hold_joints(None)
        time.sleep(seconds)

    def close(self) -> None:
        self.client.close()
        self.camera.close()

    def __enter__(self) -> RemoteBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ the links
    def _open(self, scene: SceneSpec | None, camera: str, executor: ExecutorConfig | None) -> None:
        """Ask the lab what it serves, take control of the arm, set up perception."""
        hello = self.camera.lab("HELLO")
        self.has_lab = hello is not None
        if scene is None:
            if hello is None:
                raise MarsError(
                    f"the camera server at {camera} has no lab extension to tell the scene; "
                    "give the scene file with --scene"
                )
            scene = SceneSpec.model_validate(hello["scene"])
        if hello is not None and hello.get("robot") != self._robot.name:
            raise MarsError(
                f"the lab serves the {hello.get('robot')} arm, not {self._robot.name}; "
                f"use --robot {hello.get('robot')}"
            )
        self._scene = scene
        noise = hello.get("noise") if hello is not None else None
        self._sensing = Sensing("geometric", noise, "perception")
        self.camera_names = tuple(self.camera.names)
        if not self.camera_names:
            raise MarsError(f"the camera server at {camera} serves no camera")
        self._take_control()
        self.arm = CRIArm(self.client, self._robot, _base_pose(scene, self._robot.name))
        self.executor = Executor(self.arm, self.view, executor, scene)
        self.perception = Perception(
            scene,
            self._robot,
            self.arm.T_world_base,
            make_segmenter(
                "geometric", robot=self._robot, T_world_base=self.arm.T_world_base, scene=scene
            ),
        )

    def _take_control(self) -> None:
        try:
            self.client.connect()
        except MarsError as e:
            raise LinkLost(str(e)) from None
        result = self.client.take_control()
        if not result.ok:
            self.client.close()
            raise LinkLost(
                f"the controller at {self._arm_at.host}:{self._arm_at.port} did not hand over "
                f"control: {result.status}: {result.reason}"
            )

    def _reconnect(self) -> None:
        deadline = time.monotonic() + RECONNECT_S
        why = ""
        while time.monotonic() < deadline:
            try:
                self.client.close()
                self._take_control()
                return
            except LinkLost as e:
                why = str(e)
                time.sleep(0.5)
        raise LinkLost(f"the arm's link did not come back within {RECONNECT_S:g} s: {why}")

    def _enable(self) -> None:
        """After a reset the controller is in its power-on state: clear errors, enable."""
        for step in (self.client.reset, self.client.enable):
            result = step()
            if not result.ok:
                raise LinkLost(f"{result.command}: {result.status}: {result.reason}")
        if self.client.wait_status(5.0, until=lambda s: s.ready) is None:
            raise LinkLost("the arm did not become ready within 5 s of CMD Enable")
        self.arm.hold_joints(None)


def _base_pose(scene: SceneSpec, robot: str) -> np.ndarray:
    """(4, 4) T_world_base from the scene file's placement of `robot` (position, yaw)."""
    place = scene.robot.placement(robot)
    c, s = math.cos(math.radians(place.yaw_deg)), math.sin(math.radians(place.yaw_deg))
    T = np.eye(4)
    T[:3, :3] = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    T[:3, 3] = place.pos
    return T
