"""The MuJoCo backend: a simulated robot with its senses — world, cameras, perception and the
skill executor — as the loop's `backends.protocol.Backend`.

This is what the MARS loop and `mars skill run` drive; a lab backend gives the loop the same
methods. The executor and the termination check
see only the perceived scene graph (`graph="perception"`, the default); `graph="truth"` builds
it from simulator ground truth instead, for debugging perception — never for reported figures.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from pathlib import Path

import numpy as np

from mars_skills.control.executor import Executor, ExecutorConfig
from mars_skills.control.report import ExecutionReport, step_succeeded
from mars_skills.control.scene_view import SceneView, view_of
from mars_skills.errors import MarsError, UnknownNameError
from mars_skills.observation import Observation
from mars_skills.robots import RobotSpec
from mars_skills.scene.graph import SceneGraph
from mars_skills.scene.perception import Perception
from mars_skills.scene.segmenters import SegmenterName, make_segmenter
from mars_skills.scene.truth import truth_of_world
from mars_skills.sensing import GraphSource, Sensing
from mars_skills.sim.noise import SensorNoise
from mars_skills.sim.render import MODES, WRIST, Cameras, Mode
from mars_skills.sim.scene_spec import SceneSpec
from mars_skills.sim.snapshot import WorldSnapshot
from mars_skills.sim.start_grasp import apply_start
from mars_skills.sim.tasks.task import Task
from mars_skills.sim.world import World
from mars_skills.skill import Plan, Skill
from mars_skills.types import VacuumMode


class SimSession:
    """One scene with one arm. `reset(seed)`, then `run(skill_or_plan)`; `graph()` perceives."""

    def __init__(
        self,
        scene: str | Path | SceneSpec,
        robot: str | RobotSpec | None = None,
        *,
        vacuum_mode: VacuumMode = "adhesion",
        graph: GraphSource = "perception",
        segmenter: SegmenterName = "sim",
        cameras: tuple[str, ...] | None = None,
        executor: ExecutorConfig | None = None,
        noise: str | SensorNoise | None = None,
    ) -> None:
        """`noise`: a preset name (`none`, `realsense`), a SensorNoise, or None for the scene
        file's `[sensors]` choice (`mars_skills.sim.noise`); read back as `self.noise`."""
        self.world = World(scene, robot=robot, vacuum_mode=vacuum_mode, noise=noise)
        self.cameras = Cameras(self.world)
        static = [c for c in self.cameras.names if c != WRIST]
        self.camera_names = tuple(cameras) if cameras is not None else tuple(static[:2])
        for c in self.camera_names:
            if c not in self.cameras.names:
                raise UnknownNameError("camera", c, self.cameras.names)
        self.cameras.open(self.camera_names)  # GL contexts now, not inside the first skill
        seg = (
            make_segmenter("sim")
            if segmenter == "sim"
            else make_segmenter(
                segmenter,
                robot=self.world.robot,
                T_world_base=self.world.T_world_base,
                scene=self.world.scene,
            )
        )
        self.perception = Perception(
            self.world.scene, self.world.robot, self.world.T_world_base, seg
        )
        self.graph_source: GraphSource = graph
        self.segmenter_name: SegmenterName = segmenter
        # the geometric segmenter needs colour in every frame and never sees the renderer's
        # ids (they are not rendered at all); the sim one needs colour only for lights
        self._needs_rgb_always = segmenter != "sim"
        needs_rgb = self._needs_rgb_always or bool(self.world.scene.indicators)
        self._modes: tuple[Mode, ...] = MODES if needs_rgb else ("depth", "segmentation")
        if segmenter != "sim":
            self._modes = ("rgb", "depth")
        self.executor = Executor(self.world, self.view, executor, self.world.scene)
        self.frame_hook: Callable[[], None] | None = None
        self.initial_articulations: dict[str, float] = {}
        self.initial_indicators: dict[str, bool] = {}
        self.initial_held: str | None = None
        self._start_of: str | None = None  # the task whose start `initial_*` came from
        self._start_snapshot: WorldSnapshot | None = None  # `mark_start`'s, for task oracles
        # the last perceived graph: (world.state_key(), with colour, graph), see `graph`
        self._last_graph: tuple[Hashable, bool, SceneGraph] | None = None

    @property
    def scene(self) -> SceneSpec:
        return self.world.scene

    @property
    def robot(self) -> RobotSpec:
        return self.world.robot

    @property
    def sensing(self) -> Sensing:
        """What this session perceives with (recorded with every figure it gives)."""
        return Sensing(self.segmenter_name, self.noise.name, self.graph_source)

    @property
    def noise(self) -> SensorNoise:
        """The sensor noise this session runs with (`noise.name`: the preset)."""
        return self.world.noise

    def set_start(self, task: Task) -> None:
        """Start from `task`'s declared start after every reset (replacing any start set
        before); set `initial_*` afterwards to override single names (`--set`)."""
        self.initial_articulations = dict(task.start.joints)
        self.initial_indicators = dict(task.start.indicators)
        self.initial_held = task.start.held
        self._start_of = task.name

    def reset(self, seed: int) -> None:
        """Reset the scene for `seed`, then apply `initial_articulations` / `initial_indicators`
        (e.g. a drawer that starts open), let the scene settle, and put `initial_held` into the
        gripper (MarsError naming the task when the gripper cannot hold it)."""
        self.world.reset(seed)
        apply_start(
            self.world,
            self.initial_articulations,
            self.initial_indicators,
            self.initial_held,
            self._start_of,
        )
        self.perception.reset()
        self._last_graph = None

    def observe(self, cameras: tuple[str, ...] | None = None, colour: bool = True) -> Observation:
        """RGB-D (+ segmentation in simulation) of the session's cameras and proprioception.

        With the sim segmenter, colour is needed only for light states: in a scene without
        lights, or with `colour=False`, only depth and segmentation are rendered (a colour pass
        per camera less)."""
        modes = self._modes
        if not colour and not self._needs_rgb_always:
            modes = tuple(m for m in modes if m != "rgb")
        return self.cameras.observe(cameras or self.camera_names, modes)

    def graph(self, colour: bool = True) -> SceneGraph:
        """The scene graph now: perceived (default) or from ground truth (debugging only).
        `colour=False` may leave out light states (see `observe`)."""
        if self.graph_source == "truth":
            return truth_of_world(self.world)
        # perceived once per state of the world: the loop's graph before a skill is the
        # executor's first view, the executor's last view the loop's graph after it
        key = self.world.state_key()
        last = self._last_graph
        if last is not None and last[0] == key and (last[1] or not colour):
            return last[2]
        graph = self.perception.update(self.observe(colour=colour))
        self._last_graph = (key, colour, graph)
        return graph

    def view(self, colour: bool = True) -> SceneView:
        return view_of(self.graph(colour))

    def run(self, doc: Skill | Plan) -> list[ExecutionReport]:
        """Execute a skill, or a plan's skills in order until one does not succeed."""
        steps = doc.steps if isinstance(doc, Plan) else (doc,)
        reports: list[ExecutionReport] = []
        for skill in steps:
            report = self.executor.run(skill, on_tick=self.frame_hook)
            reports.append(report)
            if not step_succeeded(skill, report):
                break
        return reports

    def image(self) -> np.ndarray:
        """The planner's and the report's picture: RGB (H, W, 3) uint8 of the first camera."""
        return self.cameras.render(self.camera_names[0], ("rgb",)).rgb

    def home(self) -> bool:
        """Move the arm back to its home posture (after a failed attempt); True once there."""
        return self.executor.home()

    def settle(self, seconds: float) -> None:
        """Let the scene come to rest for `seconds` of its own time, the arm holding."""
        self.world.step(round(seconds / self.world.timestep_s))

    def snapshot(self) -> WorldSnapshot:
        """Simulator ground truth, for a task oracle's scoring only (no agent sees it)."""
        return self.world.snapshot()

    def mark_start(self) -> None:
        """Take the scene now as the start that `task_done` compares with (scoring only)."""
        self._start_snapshot = self.world.snapshot()

    def task_done(self, task: Task) -> bool:
        """Whether `task` is done now against the last `mark_start` (ground truth, scoring
        only); MarsError when nothing was marked."""
        if self._start_snapshot is None:
            raise MarsError("task_done() needs a start: call mark_start() after reset()")
        return task.success(self._start_snapshot, self.world.snapshot())

    def close(self) -> None:
        """Release the render contexts (also on leaving a `with SimSession(...)` block)."""
        self.cameras.close()

    def __enter__(self) -> SimSession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class FrameRecorder:
    """Collects RGB frames of one camera at `fps` (sim time) for a video of an execution."""

    def __init__(self, session: SimSession, camera: str, fps: float = 10.0) -> None:
        if camera not in session.cameras.names:
            raise UnknownNameError("camera", camera, session.cameras.names)
        self.session, self.camera, self.period_s = session, camera, 1.0 / fps
        self.frames: list[np.ndarray] = []
        self._next = -1.0

    def __call__(self) -> None:
        t = self.session.world.time_s
        if t >= self._next:
            self._next = t + self.period_s
            self.frames.append(self.session.cameras.render(self.camera, ("rgb",)).rgb)

    def save(self, path: Path, fps: float = 10.0) -> Path:
        """Write .gif (Pillow) or .mp4 (needs the optional `video` extra: imageio-ffmpeg)."""
        if not self.frames:
            raise MarsError("no frames were recorded")
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.suffix == ".gif":
            from PIL import Image

            imgs = [Image.fromarray(f) for f in self.frames]
            imgs[0].save(
                path, save_all=True, append_images=imgs[1:], duration=int(1000 / fps), loop=0
            )
            return path
        if path.suffix == ".mp4":
            try:
                import imageio.v2 as imageio
            except ImportError:
                raise MarsError(
                    "writing .mp4 needs imageio-ffmpeg: pip install "
                    "'mars-skills[video]' (or write a .gif)"
                ) from None
            imageio.mimwrite(path, self.frames, fps=fps)
            return path
        raise MarsError(f"unknown video format {path.suffix!r}; valid: .gif, .mp4")
