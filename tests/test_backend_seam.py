"""The backend seam: the MuJoCo world is an `Arm` and its cameras a `CameraSource`; the
executor runs on anything with those methods and refuses OSC on an arm without a torque
mode; control imports no simulator module."""

from __future__ import annotations

import ast
from pathlib import Path

from mars_skills.backends.protocol import Arm, CameraSource
from mars_skills.backends.sim import SimSession
from mars_skills.observation import Observation
from mars_skills.scene.graph import SceneGraph
from mars_skills.sim.render import Cameras
from mars_skills.sim.world import World
from mars_skills.skill import load_document

ROOT = Path(__file__).resolve().parents[1]
PRESS = ROOT / "examples/skills/calvin_articulated/press_button_led_on.json"


def test_the_world_and_its_cameras_are_backends() -> None:
    world = World("tabletop")
    assert isinstance(world, Arm)
    with Cameras(world) as cams:
        assert isinstance(cams, CameraSource)
    world.reset(0)
    k0 = world.state_key()
    world.step(1)
    assert world.state_key() != k0


class PositionOnlyArm:
    """A lab arm that takes joint targets only: the world's methods, no torque mode."""

    def __init__(self, world: World) -> None:
        self._w = world
        self.robot = world.robot

    def __getattr__(self, name: str) -> object:
        if name == "set_joint_torques":
            raise AssertionError("the executor must not command torques on this arm")
        return getattr(self._w, name)

    @property
    def torque_mode(self) -> bool:
        return False


def test_osc_on_an_arm_without_torque_mode_is_refused_with_the_reason() -> None:
    with SimSession("calvin") as session:
        session.reset(0)
        session.executor.backend = PositionOnlyArm(session.world)  # type: ignore[assignment]
        doc = load_document(PRESS)
        report = session.run(doc)[0]
    assert report.status == "refused"
    assert "no torque mode" in report.reason and "mpc" in report.reason


def test_control_imports_no_simulator_module() -> None:
    """Executor, controllers and IK depend on the backend protocol, never on the MuJoCo world
    (the scene file's schema is the only `sim` module they read)."""
    allowed = {"mars_skills.sim.scene_spec"}
    for path in sorted((ROOT / "src/mars_skills/control").glob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module:
                mod = node.module
                if mod.startswith("mars_skills.sim") and mod not in allowed:
                    raise AssertionError(f"{path.name} imports {mod}")


def test_a_sim_session_perceives_once_per_state_of_the_world() -> None:
    """graph() at an unchanged world returns the graph it perceived (colour only if that one
    had it); a step or a reset perceives again."""
    with SimSession("tabletop") as session:
        session.reset(0)
        updates: list[Observation] = []
        update = session.perception.update

        def counted_update(obs: Observation) -> SceneGraph:
            updates.append(obs)
            return update(obs)

        session.perception.update = counted_update  # type: ignore[method-assign]
        g = session.graph(colour=False)
        assert session.graph(colour=False) is g and len(updates) == 1
        g_colour = session.graph()  # colour asked, the last one had none
        assert len(updates) == 2
        assert session.graph(colour=False) is g_colour and session.graph() is g_colour
        session.world.step(1)
        assert session.graph() is not g_colour and len(updates) == 3
        session.reset(0)
        session.graph()
        assert len(updates) == 4
