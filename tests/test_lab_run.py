"""The MARS loop over links only: `mars run --backend cri://… --camera tcp://…` against
`mars lab serve` (a real subprocess, real sockets, real MuJoCo on the lab's side), link loss in
the middle of a skill, and the camera link's LAB extension."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from mars_skills.agents.offline import OfflineMonitor, OfflinePlanner
from mars_skills.backends.camera_link import CameraClient, CameraServer, FolderFeed
from mars_skills.backends.remote import RemoteBackend
from mars_skills.backends.sim import SimSession
from mars_skills.cli import app
from mars_skills.errors import MarsError
from mars_skills.lab import CRIControllerSim
from mars_skills.lab.episodes import LabEpisodes
from mars_skills.loop import LoopConfig, run_loop
from mars_skills.memory import SkillMemory
from mars_skills.sim.render import Cameras
from mars_skills.sim.tasks import get_task
from mars_skills.sim.world import World
from mars_skills.trace import Trace

runner = CliRunner()


@pytest.fixture
def lab_process() -> Iterator[tuple[int, int]]:
    """`mars lab serve` on free ports in its own process: (cri port, camera port)."""
    proc = subprocess.Popen(
        [str(Path(sys.executable).parent / "mars"), "lab", "serve", "--scene", "tabletop",
         "--robot", "rebel", "--cri-port", "0", "--camera-port", "0", "--duration", "240"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    assert proc.stdout is not None
    line = proc.stdout.readline()
    ports = re.findall(r"127\.0\.0\.1:(\d+)", line)
    assert len(ports) == 2, line
    yield int(ports[0]), int(ports[1])
    proc.terminate()
    proc.wait(10)
    proc.stdout.close()


def test_run_over_the_links_holds_no_simulator(lab_process, tmp_path, monkeypatch) -> None:
    cri_port, camera_port = lab_process

    def no_simulator(*args: object, **kwargs: object) -> None:
        raise AssertionError("the run process built simulator state")

    for cls in (World, Cameras, SimSession):
        monkeypatch.setattr(cls, "__init__", no_simulator)
    out = tmp_path / "trace"
    result = runner.invoke(
        app,
        ["run", "put the cup into the basket", "--backend", f"cri://127.0.0.1:{cri_port}",
         "--camera", f"tcp://127.0.0.1:{camera_port}", "--robot", "rebel", "--task",
         "cup_in_basket", "--trials", "1", "--max-skills", "3", "--memory",
         str(tmp_path / "mem"), "--out", str(out), "--json"],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scene"] == "tabletop" and summary["robot"] == "rebel"
    assert summary["perception"]["segmenter"] == "geometric"
    assert summary["S_R"] is not None  # scored by the lab, over the LAB extension
    kinds = [json.loads(x)["kind"] for x in (out / "events.jsonl").read_text().splitlines()]
    assert "execution" in kinds and "oracle" in kinds


def test_cli_link_flags_are_checked_before_any_work() -> None:
    cases = [
        (["--backend", "cri://127.0.0.1:3921"], "--backend and --camera go together"),
        (["--backend", "cri://127.0.0.1:3921", "--camera", "tcp://127.0.0.1:9",
          "--segmenter", "sim"], "always geometric"),
        (["--backend", "rtde://x:1", "--camera", "tcp://127.0.0.1:9", "--robot", "rebel"],
         "write cri://HOST:PORT"),
        (["--backend", "cri://127.0.0.1:3921", "--camera", "tcp://127.0.0.1:9",
          "--noise", "realsense"], "their own"),
    ]  # fmt: skip
    for flags, says in cases:
        result = runner.invoke(app, ["run", "open the drawer", *flags])
        assert result.exit_code == 2, result.output
        assert says in result.output and "Traceback" not in result.output


@pytest.fixture
def lab(make_world) -> Iterator[tuple[CRIControllerSim, CameraServer]]:
    """A lab in this process (for faults and the LAB requests), on free ports."""
    world = make_world("tabletop", "rebel")
    sim = CRIControllerSim(world, "127.0.0.1", 0, seed=0).start()
    from mars_skills.backends.camera_link import SimCameraFeed

    feed = SimCameraFeed(Cameras(world), ["front", "side"], lock=sim.lock)
    server = CameraServer(feed, "127.0.0.1", 0, lab=LabEpisodes(sim, "none"))
    yield sim, server
    server.close()
    sim.close()
    feed.close()


def test_link_loss_mid_skill_ends_it_and_the_run_goes_on(lab, tmp_path) -> None:
    sim, server = lab
    backend = RemoteBackend(
        f"cri://127.0.0.1:{sim.port}", f"tcp://127.0.0.1:{server.port}", "rebel"
    )
    task = get_task(backend.scene, "cup_in_basket", "rebel")
    backend.set_start(task)
    cut_at: list[float] = []
    run_skill = backend.executor.run

    def run_and_cut(skill, on_tick=None):  # cut the link 1.5 s into the first skill
        if not cut_at:
            timer = threading.Timer(1.5, lambda: (cut_at.append(time.monotonic()),
                                                  sim.inject("link_loss")))  # fmt: skip
            timer.start()
        report = run_skill(skill, on_tick)
        reports.append((time.monotonic(), report))
        return report

    reports: list = []
    backend.executor.run = run_and_cut  # type: ignore[method-assign]
    memory = SkillMemory(tmp_path / "mem")
    with backend:
        result = run_loop(
            backend,
            "put the cup into the basket",
            OfflinePlanner(),
            OfflineMonitor(seed=0),
            LoopConfig(trials=2, max_skills=2),
            task=task,
            memory=memory,
            trace=Trace(tmp_path / "trace"),
        )
        joints_after = sim.world.joint_velocities()
    ended_at, first = reports[0]
    assert first.status == "link_lost" and first.safety_events[0].kind == "link_lost"
    assert ended_at - cut_at[0] < 1.5  # within the watchdog time
    assert np.max(np.abs(joints_after)) < 0.05  # the lab's watchdog stopped the arm
    assert result.trials[0].stop_reason.startswith("link lost")
    assert result.error is None and len(result.trials) == 2
    assert result.trials[1].skills_executed >= 1  # reconnected: the run went on
    events = [json.loads(x) for x in (tmp_path / "trace/events.jsonl").read_text().splitlines()]
    lost = [e for e in events if e["kind"] == "link_lost"]
    assert lost and lost[0]["trial"] == 0
    assert not [e for e in events if e["kind"] == "verdict" and e["trial"] == 0]
    assert not [e for e in events if e["kind"] == "memory_write" and e["trial"] == 0]
    assert (tmp_path / "trace/summary.json").exists()


def test_lab_requests_answer_and_refuse_in_one_line(lab) -> None:
    _, server = lab
    client = CameraClient("127.0.0.1", server.port)
    hello = client.lab("HELLO")
    assert hello is not None and hello["robot"] == "rebel" and hello["scene"]["name"] == "tabletop"
    assert client.lab('RESET {"seed": 3, "task": null, "set": {}}') == {"seed": 3, "task": None}
    assert client.lab("MARK") == {"marked": True}
    assert client.lab("SCORE cup_in_basket") == {"task": "cup_in_basket", "done": False}
    for bad, says in [
        ("SCORE no_such_task", "valid: "),
        ("RESET seed=3", "needs a JSON object"),
        ('RESET {"seed": 1, "set": {"lid": 0.1}}', "no jointed part"),
        ("DANCE", "valid: HELLO"),
    ]:
        with pytest.raises(MarsError, match=says) as e:
            client.lab(bad)
        assert "\n" not in str(e.value)
    assert client.names == ["front", "side"]  # the connection stays usable
    client.close()


def test_a_plain_camera_has_no_lab_and_the_run_needs_a_scene(tmp_path) -> None:
    (tmp_path / "front").mkdir()
    with CameraServer(FolderFeed(tmp_path)) as server:
        client = CameraClient("127.0.0.1", server.port)
        assert client.lab("HELLO") is None
        client.close()
        with pytest.raises(MarsError, match="give the scene file with --scene"):
            RemoteBackend("cri://127.0.0.1:1", f"tcp://127.0.0.1:{server.port}", "rebel")


def test_unreachable_arm_is_one_line(lab) -> None:
    _, server = lab
    result = runner.invoke(
        app,
        ["run", "put the cup into the basket", "--backend", "cri://127.0.0.1:1", "--camera",
         f"tcp://127.0.0.1:{server.port}", "--robot", "rebel"],
    )  # fmt: skip
    assert result.exit_code == 2
    assert "cannot reach the CRI controller at 127.0.0.1:1" in result.output


def test_bench_cri_short_soak_keeps_the_keepalive() -> None:
    result = runner.invoke(app, ["bench", "cri", "--seconds", "3", "--commands", "50", "--json"])
    assert result.exit_code == 0, result.output
    figures = json.loads(result.output)
    assert figures["control_kept"] and figures["link_state"] == "connected"
    assert figures["keepalive_max_gap_ms"] < 1000 * figures["watchdog_s"] / 2
    assert figures["status_rate_hz"]["received"] > 10
    assert 0 < figures["round_trip_ms"]["median"] <= figures["round_trip_ms"]["p99"]


@pytest.fixture
def cri_arm(lab):
    """A CRIArm holding active control of the in-process lab's ReBeL; closed afterwards."""
    from mars_skills.backends.cri.client import CRIClient
    from mars_skills.backends.cri_arm import CRIArm

    sim, _ = lab
    client = CRIClient("127.0.0.1", sim.port, alive_rate_hz=50.0)
    client.connect()
    assert client.take_control().ok
    yield CRIArm(client, sim.world.robot, sim.world.T_world_base)
    client.close()


def test_cri_arm_tracks_a_streamed_path_and_stops_inside_a_joint_limit(lab, cri_arm) -> None:
    sim, _ = lab
    arm = cri_arm
    q0 = arm.joint_positions()
    errors = []
    t0 = arm.time_s
    while arm.time_s - t0 < 3.0:  # a 0.3 rad sway of the base at up to 27°/s
        t = arm.time_s - t0
        q = q0 + np.r_[0.3 * np.sin(np.pi * t / 2), 0, 0, 0, 0, 0]
        qd = np.r_[0.3 * np.pi / 2 * np.cos(np.pi * t / 2), 0, 0, 0, 0, 0]
        arm.hold_joints(q, qd)
        arm.step()
        with sim.lock:
            errors.append(float(np.max(np.abs(sim.world.joint_positions() - q))))
    assert np.median(errors[25:]) < np.radians(0.5)
    hi = np.asarray(sim.world.robot.q_max_rad)
    beyond = arm.joint_positions().copy()
    beyond[0] = hi[0] + 0.5
    t0 = arm.time_s
    while arm.time_s - t0 < 12.0:  # J1 driven at its limit and past it
        arm.hold_joints(beyond, np.zeros(6))
        arm.step()
    with sim.lock:
        q_end = sim.world.joint_positions()
    assert hi[0] - np.radians(2.0) < q_end[0] <= hi[0] + np.radians(0.2)  # stops 1.5° inside
    assert arm.fault() is None  # a joint at its limit is no contact


def test_cri_arm_reports_a_contact_when_held_back_from_its_set_point(lab, cri_arm) -> None:
    sim, _ = lab
    arm = cri_arm
    q0 = arm.joint_positions()
    t0 = arm.time_s
    while arm.time_s - t0 < 1.0:
        arm.hold_joints(q0, np.zeros(6))
        arm.step()
    assert arm.fault() is None  # holding still: no following error
    status = sim.controller.status

    def held_back():  # the controller reports its set-point 5° ahead of the arm on A5
        s = status()
        ahead = list(s.joints_setpoint_deg)
        ahead[4] = s.joints_actual_deg[4] + 5.0
        return replace(s, joints_setpoint_deg=tuple(ahead))

    sim.controller.status = held_back  # type: ignore[method-assign]
    deadline = arm.time_s + 1.0
    fault = None
    while fault is None and arm.time_s < deadline:
        time.sleep(0.02)
        fault = arm.fault()
    assert fault is not None and fault.kind == "contact" and "axis A5" in fault.reason
