"""`mars lab serve`: the simulated world served as the igus ReBeL's controller over CRI."""

from __future__ import annotations

import time
from typing import Annotated

import typer

from mars_skills.cli.common import (
    JsonOpt,
    NoiseOpt,
    SceneOpt,
    SeedOpt,
    bench_app,
    out,
    print_json,
    sensing,
    user_errors,
)

lab_app = typer.Typer(
    no_args_is_help=True, help="The lab: the simulated world served as a real robot (CRI)."
)


@lab_app.command("serve")
@user_errors
def lab_serve(
    scene: SceneOpt = "tabletop",
    robot: Annotated[str, typer.Option("--robot", "-r", help="The arm; CRI serves rebel.")] = (
        "rebel"
    ),
    cri_port: Annotated[
        int,
        typer.Option(
            "--cri-port", min=0, max=65535, help="TCP port (iRC simulation: 3921-3931; 0: any)."
        ),
    ] = 3921,
    host: Annotated[
        str, typer.Option(help="Address to listen on (0.0.0.0 for other machines).")
    ] = "127.0.0.1",
    seed: SeedOpt = 0,
    fault: Annotated[
        list[str] | None,
        typer.Option(
            "--fault",
            help="Inject KIND@SECONDS after start (repeatable); kinds: link_loss, exec_error, "
            "estop.",
        ),
    ] = None,
    status_rate: Annotated[
        float, typer.Option(min=1.0, max=250.0, help="STATUS messages per second.")
    ] = 20.0,
    watchdog: Annotated[
        float, typer.Option(min=0.05, help="Keep-alive silence (s) that drops control.")
    ] = 1.0,
    duration: Annotated[
        float | None, typer.Option(min=0.0, help="Stop after this many seconds (default: Ctrl-C).")
    ] = None,
    camera_port: Annotated[
        int,
        typer.Option("--camera-port", min=0, max=65535, help="RGB-D camera link port (0: any)."),
    ] = 8765,
    cameras: Annotated[
        list[str] | None,
        typer.Option("--camera", help="A camera to serve (repeatable; default: the two views)."),
    ] = None,
    noise: NoiseOpt = None,
) -> None:
    """Serve the scene's world in real time as a CRI controller, its cameras as RGB-D frames
    over the camera link (with the lab extension: resets and scoring), until Ctrl-C."""
    from mars_skills.backends.camera_link import CameraServer, SimCameraFeed
    from mars_skills.lab import CRIControllerSim, LabError, parse_fault
    from mars_skills.lab.episodes import LabEpisodes
    from mars_skills.sim.render import WRIST, Cameras
    from mars_skills.sim.world import World

    faults = [parse_fault(f) for f in fault or []]
    world = World(scene, robot=robot, noise=sensing("sim", noise).noise)
    sim = CRIControllerSim(
        world,
        host,
        cri_port,
        seed=seed,
        status_rate_hz=status_rate,
        watchdog_s=watchdog,
        faults=faults,
    )
    views = Cameras(world)
    names = cameras or [c for c in views.names if c != WRIST][:2]
    feed = SimCameraFeed(views, names, lock=sim.lock)
    sim.start()
    try:
        server = CameraServer(feed, host, camera_port, lab=LabEpisodes(sim, world.noise.name))
    except OSError as e:
        sim.close()
        feed.close()
        raise LabError(
            f"cannot serve cameras on {host}:{camera_port}: {e.strerror or e}; pick a free port "
            "with --camera-port"
        ) from None
    out.print(
        f"serving {world.scene.name} with {world.robot.name} as a CRI controller on "
        f"{host}:{sim.port} and cameras {', '.join(names)} on {host}:{server.port} "
        f"(seed {seed}, {world.noise.name} noise); Ctrl-C stops",
        markup=False,
        highlight=False,
        soft_wrap=True,
    )
    reported = 0
    try:
        while duration is None or sim.clock_s < duration:
            time.sleep(0.1)
            for f, at_s in sim.fired[reported:]:
                out.print(f"fault {f.kind} at {at_s:.2f} s", markup=False, highlight=False)
            reported = len(sim.fired)
            if sim.failure:
                raise LabError(f"the lab stopped: {sim.failure}")
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
        sim.close()
        feed.close()
    out.print("stopped", markup=False, highlight=False)


@bench_app.command("cri")
@user_errors
def bench_cri(
    seconds: Annotated[float, typer.Option(min=1.0, help="Soak length (s).")] = 30.0,
    commands: Annotated[int, typer.Option(min=1, help="Commands timed for the round trip.")] = 500,
    status_rate: Annotated[
        float, typer.Option(min=1.0, max=250.0, help="The lab's STATUS rate (Hz).")
    ] = 20.0,
    as_json: JsonOpt = False,
) -> None:
    """The CRI link on loopback: command round trip, STATUS rate, keep-alive soak."""
    from mars_skills.bench.cri import run

    result = run(seconds, commands, status_rate)
    if as_json:
        print_json(result)
        return
    rt = result["round_trip_ms"]
    out.print(
        f"round trip median {rt['median']} ms, p99 {rt['p99']} ms; STATUS "
        f"{result['status_rate_hz']['received']} Hz; soak {result['soak_s']} s, keep-alive max "
        f"gap {result['keepalive_max_gap_ms']} ms (watchdog {result['watchdog_s']} s), control "
        f"kept: {result['control_kept']}",
        markup=False,
        highlight=False,
    )
