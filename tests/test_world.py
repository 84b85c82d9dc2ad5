"""The World: seeded resets, the arm's hold mode, indicators, contacts, grippers."""

from __future__ import annotations

import numpy as np
import pytest

from mars_skills.errors import UnknownNameError
from mars_skills.sim.scene_loader import load_scene
from mars_skills.sim.scene_spec import SceneSpec
from mars_skills.sim.world import World

SCENES_ROBOTS = [(s, r) for s in ("tabletop", "calvin") for r in ("ur10", "ur10e", "rebel")]


@pytest.mark.parametrize(("scene", "robot"), SCENES_ROBOTS)
def test_every_robot_compiles_in_every_scene_and_holds_its_pose(make_world, scene, robot):
    w: World = make_world(scene, robot)
    w.reset(0)
    q0 = w.joint_positions()
    w.step(int(1.0 / w.timestep_s))
    assert np.all(np.isfinite(w.data.qpos))
    assert np.max(np.abs(w.joint_positions() - q0)) < np.radians(1.0)
    p_tcp, R = w.tcp_pose()
    assert R[2, 2] < -0.95, "home pose points the tool down"
    assert p_tcp[2] > 0.05


@pytest.mark.parametrize("scene", ["tabletop", "calvin"])
def test_same_seed_same_state_other_seed_other_state(make_world, scene):
    w: World = make_world(scene, "ur10")
    w.reset(3)
    a = w.data.qpos.copy()
    w.step(50)
    w.reset(3)
    b = w.data.qpos.copy()
    w.reset(4)
    c = w.data.qpos.copy()
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_free_objects_rest_after_reset(make_world):
    """Randomized initial poses never overlap: nothing jumps when physics starts."""
    for scene in ("tabletop", "calvin"):
        w: World = make_world(scene, "ur10")
        for seed in range(5):
            w.reset(seed)
            before = {n: w.object_pose(n)[0] for n in w._free_qadr}
            w.step(int(0.5 / w.timestep_s))
            for n, p in before.items():
                moved = np.linalg.norm(w.object_pose(n)[0] - p)
                assert moved < 0.01, f"{scene} seed {seed}: {n} moved {moved:.3f} m at rest"


def test_button_toggles_led_on_each_press_and_switch_drives_bulb(make_world):
    w: World = make_world("calvin", "ur10e")
    w.reset(0)
    w.set_indicator("led", False)
    w.set_indicator("lightbulb", False)
    for expected in (True, False, True):
        w.data.qpos[w.model.jnt_qposadr[w._joint["button"]]] = 0.02  # pressed down
        w.step(1)
        assert w.indicator("led") is expected
        w.step(int(0.5 / w.timestep_s))  # spring returns it
        assert w.articulation("button") < 0.01
        assert w.indicator("led") is expected
    w.set_articulation("switch", 0.08)
    w.step(1)
    assert w.indicator("lightbulb") is True
    w.set_articulation("switch", 0.01)
    w.step(1)
    assert w.indicator("lightbulb") is False


def test_indicator_colour_is_visible_in_the_model(make_world):
    w: World = make_world("calvin", "ur10e")
    w.reset(0)
    spec = next(i for i in w.scene.indicators if i.name == "led")
    geoms = w._vis_geoms[spec.object]
    w.set_indicator("led", True)
    assert np.allclose(w.model.geom_rgba[geoms], spec.on_rgba)
    w.set_indicator("led", False)
    assert np.allclose(w.model.geom_rgba[geoms], spec.off_rgba)


def test_weld_vacuum_attaches_only_the_object_at_the_pad(make_world):
    w: World = make_world("tabletop", "ur10", "weld")
    w.reset(0)
    p_tcp, R = w.tcp_pose()
    cube = w.scene.object("cube")
    half_z = cube.geoms[0].size[2]
    # put the cube right under the pad (tool z points down), then switch suction on
    w.set_object_pose("cube", p_tcp + R[:, 2] * half_z, np.array([1.0, 0, 0, 0]))
    w.set_vacuum(True)
    assert w.gripper_state().holding
    q = w.joint_positions()
    q[1] -= 0.15  # shoulder lift: raises the tool
    w.hold_joints(q)
    w.step(int(1.0 / w.timestep_s))
    p_cube, _ = w.object_pose("cube")
    p_tcp2, _ = w.tcp_pose()
    assert np.linalg.norm(p_cube - (p_tcp2 + R[:, 2] * half_z)) < 0.01
    w.set_vacuum(False)
    assert not w.gripper_state().holding
    w.step(int(1.0 / w.timestep_s))
    assert w.object_pose("cube")[0][2] < p_cube[2] - 0.05, "released cube falls"


def test_parallel_gripper_opens_and_closes(make_world):
    w: World = make_world("calvin", "ur10e")
    w.reset(0)
    assert w.gripper_state().opening_m == pytest.approx(0.085, abs=0.003)
    w.set_gripper_opening(0.0)
    w.step(int(0.5 / w.timestep_s))
    assert w.gripper_state().opening_m < 0.003
    w.set_gripper_opening(0.085)
    w.step(int(0.5 / w.timestep_s))
    assert w.gripper_state().opening_m > 0.08


def test_torque_commands_are_clipped_to_the_embodiment(make_world):
    w: World = make_world("tabletop", "rebel")
    w.reset(0)
    w.set_joint_torques(np.full(6, 1e6))
    w.step(1)
    assert np.allclose(w.data.ctrl[w._arm_act], w.torque_max_nm)


def test_contacts_report_objects_by_name(make_world):
    w: World = make_world("tabletop", "ur10")
    w.reset(0)
    w.step(10)
    assert frozenset({"cube", "table"}) in w.contacts()
    snap = w.snapshot()
    assert "table" in snap.touching("cube")
    lo, hi = snap.objects["cube"].aabb_min_m, snap.objects["cube"].aabb_max_m
    assert np.all(hi > lo)
    assert np.allclose((lo + hi) / 2, snap.objects["cube"].pos_m, atol=0.01)


def test_unknown_names_list_the_valid_ones(make_world):
    w: World = make_world("tabletop", "ur10")
    with pytest.raises(UnknownNameError, match=r"valid: .*cube"):
        w.object_pose("mug")
    with pytest.raises(UnknownNameError, match="unknown robot 'panda'; valid: rebel, ur10, ur10e"):
        World("tabletop", robot="panda")
    with pytest.raises(UnknownNameError, match="unknown scene 'kitchen'; valid: calvin, tabletop"):
        World("kitchen")


def test_jointed_parts_stay_where_they_are_pushed(make_world):
    """Dry friction holds the switch lever against its weight on the slope (no creep)."""
    w: World = make_world("calvin", "ur10e")
    w.reset(0)
    w.set_articulation("switch", 0.088)
    w.step(int(10.0 / w.timestep_s))
    assert w.articulation("switch") > 0.083
    assert w.indicator("lightbulb") is True


def test_a_held_block_counts_as_held_on_every_step():
    """A closed grip chatters (its opening swings a few mm every ~20 steps); the ground truth
    still sees the lifted block held by the robot alone on each step, or a task's score would
    depend on the step it is taken at."""
    from mars_skills.agents.offline import OfflinePlanner
    from mars_skills.agents.protocol import PlannerContext
    from mars_skills.backends.sim import SimSession

    with SimSession("calvin", robot="ur10e") as session:
        session.reset(0)
        graph = session.graph()
        ctx = PlannerContext("lift the red block", graph, None, "ur10e", "parallel", (), ())
        (report,) = session.run(OfflinePlanner().propose(ctx))[:1]
        assert report.telemetry is not None and report.telemetry.gripper_holding_at_end
        missed = 0
        for _ in range(200):
            session.world.step(1)
            missed += session.world.snapshot().bodies_touching("red_block") != {"robot"}
        assert missed == 0
        session.reset(0)  # at home, near nothing: the robot touches nothing
        assert session.world.snapshot().bodies_touching("robot") == set()


def _sleep_off(scene: str) -> SceneSpec:
    spec = load_scene(scene)
    return spec.model_copy(update={"sleep": False})


def test_objects_asleep_on_the_desk_still_touch_it_for_the_oracle(make_world):
    """MuJoCo skips collisions inside a sleeping island; ground truth must not."""
    w: World = make_world("calvin", "ur10e")
    assert w.scene.sleep
    w.reset(0)
    w.step(500)
    blocks = [n for n in w.object_names if n.endswith("_block")]
    asleep = [n for n in blocks if w.data.tree_asleep[w.model.body_treeid[w._body[n]]] >= 0]
    assert asleep, "no block fell asleep: the test checks nothing"
    awake = World(_sleep_off("calvin"), robot="ur10e")
    awake.reset(0)
    awake.step(500)
    for n in asleep:
        assert w.snapshot().touching(n) == awake.snapshot().touching(n)
        assert w.snapshot().touching(n)  # it rests on something


def test_a_sleeping_block_wakes_when_teleported(make_world):
    w: World = make_world("calvin", "ur10e")
    w.reset(0)
    w.step(500)
    name = next(n for n in w.object_names if n.endswith("_block"))
    tree = w.model.body_treeid[w._body[name]]
    assert w.data.tree_asleep[tree] >= 0
    p, q = w.object_pose(name)
    w.set_object_pose(name, p + np.array([0.0, 0.0, 0.05]), q)  # lift it in the air
    w.step(200)
    p1, _ = w.object_pose(name)
    assert p1[2] < p[2] + 0.01, "a block teleported above the desk must fall back"


def test_the_joint_hold_gives_the_same_torques_as_its_numpy_form(make_world):
    """`_apply_arm_command` runs in Python floats; this is the law it must equal bit for bit."""
    w: World = make_world("tabletop", "rebel")
    w.reset(0)
    rng = np.random.default_rng(0)
    for _ in range(20):
        q_star, qd_star = w.joint_positions() + rng.normal(0, 0.3, 6), rng.normal(0, 0.5, 6)
        w.hold_joints(q_star, qd_star)
        w.step(int(rng.integers(1, 30)))
        q_hold = np.array(w._q_hold)
        m = w.data.M[w._arm_mdiag]
        tau = w._kp * (q_hold - w.joint_positions())
        tau = tau + (w._kd_per_sqrt_m * np.sqrt(m)) * (np.array(w._qd_hold) - w.joint_velocities())
        tau = np.clip(tau + w.data.qfrc_bias[w._arm_v], -w.torque_max_nm, w.torque_max_nm)
        w._apply_arm_command()
        assert np.array_equal(w.data.ctrl[w._arm_act], tau)


def test_fixtures_moved_by_noise_move_in_a_sleeping_scene():
    """A sleeping scene computes static bodies once per reset: the fixture shift that sensor
    noise applies at each reset must still move the desk and what hangs on it."""
    spec = load_scene("calvin")
    assert spec.sleep
    asleep = World(spec, robot="ur10e", noise="realsense")
    awake = World(spec.model_copy(update={"sleep": False}), robot="ur10e", noise="realsense")
    for seed in (0, 3):  # the second reset must not keep the first one's poses
        asleep.reset(seed)
        awake.reset(seed)
        for name in ("desk", "drawer"):
            b = asleep._body[name]
            assert np.allclose(asleep.data.xpos[b], awake.data.xpos[b], atol=1e-6), (seed, name)
        desk = asleep.model.geom_bodyid == asleep._body["desk"]
        assert np.allclose(asleep.data.geom_xpos[desk], awake.data.geom_xpos[desk], atol=1e-6)
