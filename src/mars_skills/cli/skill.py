"""`mars skill schema|validate|run` and `mars bench control|skills`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer
from rich.markup import escape
from rich.table import Table
from rich.text import Text

from mars_skills.cli.common import (
    JsonOpt,
    NoiseOpt,
    RobotOpt,
    SceneOpt,
    SeedOpt,
    SegmenterChoice,
    SegmenterOpt,
    bench_app,
    fail,
    out,
    print_json,
    sensing,
    user_errors,
)
from mars_skills.errors import MarsError

skill_app = typer.Typer(no_args_is_help=True, help="Skills as JSON documents: schema, check, run.")


@skill_app.command("schema")
def schema() -> None:
    """Print the JSON Schema of a skill document."""
    from mars_skills.skill import skill_schema

    print_json(skill_schema())


@skill_app.command("validate")
@user_errors
def validate(
    files: Annotated[
        list[Path],
        typer.Argument(help="Skill or plan JSON files, folders of them, or benchmark.json files."),
    ],
    scene: Annotated[
        str | None, typer.Option("--scene", "-s", help="Also check against this scene's objects.")
    ] = None,
    robot: Annotated[
        str | None, typer.Option("--robot", "-r", help="Also check against this arm's limits.")
    ] = None,
) -> None:
    """Check skill/plan files; name every bad field (one line each). Exit 2 if any is bad.

    Alone, a document is checked against the schema (fields, finite numbers, grasp candidate
    names). With --scene (and --robot; default: the scene's) also the objects it names and the
    arm's speed, force and gain limits. A `benchmark.json` is checked as a case list (its
    documents exist and validate). A folder means every .json file in it."""
    from mars_skills.robots import get_robot
    from mars_skills.sim.scene_loader import load_scene
    from mars_skills.skill import SkillFileError, load_document
    from mars_skills.skill_check import check_document

    if robot is not None and scene is None:
        raise MarsError("--robot needs --scene: a skill is checked against a scene and an arm")
    spec = load_scene(scene) if scene is not None else None
    arm = get_robot(robot or spec.robot.default) if spec is not None else None
    paths: list[Path] = []
    for f in files:
        paths += sorted(f.glob("*.json")) if f.is_dir() else [f]
    bad = 0
    for f in paths:
        if f.name == BENCHMARK_FILE:
            bad += _validate_benchmark(f)
            continue
        try:
            doc = load_document(f)
        except SkillFileError as e:
            bad += 1
            for line in str(e).splitlines():
                fail(line)
            continue
        problems = [] if spec is None or arm is None else check_document(doc, spec, arm)
        for p in problems:
            fail(f"{f}: {p}")
        bad += bool(problems)
        if not problems:
            where = "" if spec is None or arm is None else f" in {spec.name} on {arm.name}"
            out.print(
                f"ok: {f} ({doc.kind} {doc.name!r}){where}",
                highlight=False,
                markup=False,
                soft_wrap=True,
            )
    if bad:
        raise typer.Exit(2)


BENCHMARK_FILE = "benchmark.json"


def _validate_benchmark(path: Path) -> int:
    """Check a benchmark case list and the documents it names; 1 if bad, else 0."""
    from mars_skills.bench.skills import cases_in
    from mars_skills.skill import SkillFileError, load_document

    try:
        cases = cases_in(path, path.parent)
    except MarsError as e:
        fail(str(e))
        return 1
    bad = 0
    for doc in dict.fromkeys(d for c in cases for d in (c.document, c.setup) if d is not None):
        try:
            load_document(path.parent / doc)
        except SkillFileError as e:
            bad = 1
            fail(f"{path}: document {doc}: {str(e).splitlines()[0]}")
    if not bad:
        out.print(
            f"ok: {path} (benchmark, {len(cases)} cases)",
            highlight=False,
            markup=False,
            soft_wrap=True,
        )
    return bad


@skill_app.command("run")
@user_errors
def run(
    file: Annotated[Path, typer.Argument(help="A skill or plan JSON file.")],
    scene: SceneOpt = "tabletop",
    robot: RobotOpt = None,
    seed: SeedOpt = 0,
    task: Annotated[
        str | None, typer.Option(help="Start from this task's start state; score with it.")
    ] = None,
    video: Annotated[Path | None, typer.Option(help="Write a .gif or .mp4 of the run.")] = None,
    camera: Annotated[str, typer.Option(help="Camera for --video.")] = "front",
    graph: Annotated[str, typer.Option(help="perception (default) or truth (debug only).")] = (
        "perception"
    ),
    segmenter: SegmenterOpt = SegmenterChoice.sim,
    noise: NoiseOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Execute a skill (or plan) and print the execution report and, with --task, the oracle."""
    from mars_skills.backends.sim import FrameRecorder, SimSession
    from mars_skills.sensing import Sensing
    from mars_skills.sim.tasks import get_task
    from mars_skills.skill import load_document

    doc = load_document(file)
    sense = Sensing(str(segmenter), noise, graph)  # type: ignore[arg-type]
    if video is not None and video.is_dir():
        raise MarsError(f"--video {video} is a folder; give a file name ending in .gif or .mp4")
    with SimSession(scene, robot=robot, **sense.session_kwargs()) as session:
        oracle = get_task(session.scene, task, session.robot.name) if task else None
        if oracle is not None:
            session.set_start(oracle)
        session.reset(seed)
        recorder = FrameRecorder(session, camera) if video else None
        session.frame_hook = recorder
        start = session.world.snapshot()
        reports = session.run(doc)
        result: dict[str, Any] = {
            "scene": session.scene.name,
            "robot": session.robot.name,
            "seed": seed,
            "document": doc.name,
            "perception": sense.as_dict(),
            "reports": [r.to_dict() for r in reports],
        }
        if oracle is not None:
            session.world.step(int(0.5 / session.world.timestep_s))  # let things come to rest
            result["task"] = {
                "name": oracle.name,
                "success": oracle.success(start, session.world.snapshot()),
            }
        if recorder is not None and video is not None:
            result["video"] = str(recorder.save(video))
    if as_json:
        print_json(result)
        return
    t = Table(
        "skill",
        "status",
        "sim s",
        "wall s",
        "reason",
        title=escape(f"{doc.name} on {result['robot']}"),
    )
    for r in reports:
        t.add_row(
            Text(r.skill), r.status, f"{r.duration_s:.2f}", f"{r.wall_time_s:.2f}", Text(r.reason)
        )
    out.print(t)
    for r in reports:
        if r.telemetry is not None:
            tel = r.telemetry
            out.print(
                f"{r.skill}: path {tel.tcp_path_length_m:.2f} m, peak force "
                f"{tel.peak_contact_force_n:.0f} N, gripper events "
                f"{len(tel.gripper_events)}, target moved {tel.target_displacement_m} m",
                markup=False,
            )
    if "task" in result:
        ok = result["task"]["success"]
        out.print(
            f"oracle {result['task']['name']}: "
            + ("[green]success[/]" if ok else "[red]failure[/]")
        )
    if "video" in result:
        out.print(f"video: {result['video']}", markup=False)


@bench_app.command("control")
@user_errors
def bench_control(as_json: JsonOpt = False) -> None:
    """MPC solve, OSC step and IK step times per robot (median, p90)."""
    from mars_skills.bench import control

    result = control.run()
    if as_json:
        print_json(result)
        return
    out.print_json(data=result)


@bench_app.command("skills")
@user_errors
def bench_skills(
    trials: Annotated[int, typer.Option(help="Seeds per (task, robot): 0 … trials−1.")] = 10,
    skills: Annotated[Path, typer.Option(help="Folder with benchmark.json.")] = Path(
        "examples/skills"
    ),
    workers: Annotated[int, typer.Option(help="Worker processes.")] = 1,
    task: Annotated[list[str] | None, typer.Option(help="Only these tasks.")] = None,
    robot: Annotated[list[str] | None, typer.Option(help="Only these robots.")] = None,
    segmenter: SegmenterOpt = SegmenterChoice.sim,
    noise: NoiseOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Oracle success of the reference skills per (task, robot), each document unchanged on
    every robot it lists (the cross-embodiment matrix)."""
    from mars_skills.bench import skills as bench

    sense = sensing(segmenter, noise)
    result = bench.run(skills, trials, workers, task, robot, sense)
    if as_json:
        print_json(result)
        return
    t = Table(
        "task",
        "robot",
        "document",
        "success",
        "median sim s",
        "RTF",
        title=f"reference skills, {trials} seeds each ({sense.label})",
    )
    for r in result["summary"]:
        rtf = r["real_time_factor"]
        t.add_row(
            r["task"],
            r["robot"],
            r["document"],
            f"{100 * r['success_rate']:.0f}%",
            f"{r['median_sim_s']:.1f}",
            f"{rtf:.1f}×" if rtf else "-",
        )
    out.print(t)
    cal = result["physics_only_rtf"]
    out.print(
        f"RTF: sim seconds / wall seconds of executing the document on one process. This "
        f"machine's physics alone ran {cal['before']:.0f}× (before) and {cal['after']:.0f}× "
        "(after) real time."
    )
