"""`mars run "INSTRUCTION"`: the MARS loop (Algorithm 1) over trials, and `mars report DIR`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer
from rich.progress import Progress
from rich.table import Table

from mars_skills.cli.common import (
    JsonOpt,
    RobotOpt,
    SceneOpt,
    SeedOpt,
    out,
    print_json,
    user_errors,
)


def _agents(
    spec: str,
    planner: str | None,
    monitor: str | None,
    base_url: str | None,
    record: Path | None,
    replay: Path | None,
    max_calls: int | None,
    max_tokens: int | None,
    seed: int,
    trace: Any,
) -> tuple[Any, Any, Any]:
    """(planner, monitor, usage meter) from the --agents/--planner/--monitor specs."""
    from mars_skills.agents.offline import OfflineMonitor, OfflinePlanner

    p_spec, m_spec = planner or spec, monitor or spec
    meter = None
    if p_spec == "offline":
        p: Any = OfflinePlanner()
    else:
        from mars_skills.agents.llm_agents import LLMPlanner, make_meter

        meter = meter or make_meter(max_calls, max_tokens)
        p = LLMPlanner.from_spec(
            p_spec, base_url=base_url, record=record, replay=replay, meter=meter, trace=trace
        )
    if m_spec == "offline":
        m: Any = OfflineMonitor(seed=seed)
    else:
        from mars_skills.agents.llm_agents import LLMMonitor, make_meter

        meter = meter or make_meter(max_calls, max_tokens)
        m = LLMMonitor.from_spec(
            m_spec, base_url=base_url, record=record, replay=replay, meter=meter, trace=trace
        )
    return p, m, meter


def _apply_initial(session: Any, items: list[str]) -> None:
    """--set NAME=VALUE: a jointed object's displacement (m/rad) or an indicator on/off."""
    from mars_skills.errors import MarsError, UnknownNameError

    joints = session.world.articulation_names()
    lights = [i.name for i in session.scene.indicators]
    for item in items:
        name, eq, value = item.partition("=")
        if not eq:
            raise MarsError(f"--set {item!r}: write NAME=VALUE, e.g. drawer=0.22 or led=on")
        if name in lights:
            if value.lower() not in ("on", "off", "true", "false", "1", "0"):
                raise MarsError(f"--set {item!r}: an indicator is on or off")
            session.initial_indicators[name] = value.lower() in ("on", "true", "1")
        elif name in joints:
            try:
                session.initial_articulations[name] = float(value)
            except ValueError:
                raise MarsError(f"--set {item!r}: {value!r} is not a number") from None
        else:
            raise UnknownNameError("jointed object or indicator", name, [*joints, *lights])


@user_errors
def run(
    instruction: Annotated[str, typer.Argument(help="What the robot should do.")],
    scene: SceneOpt = "tabletop",
    robot: RobotOpt = None,
    task: Annotated[str | None, typer.Option(help="Score trials with this task's oracle.")] = None,
    agents: Annotated[str, typer.Option(help="offline | openai:MODEL | anthropic:MODEL")] = (
        "offline"
    ),
    planner: Annotated[str | None, typer.Option(help="Planner spec (overrides --agents).")] = None,
    monitor: Annotated[str | None, typer.Option(help="Monitor spec (overrides --agents).")] = None,
    base_url: Annotated[str | None, typer.Option(help="OpenAI-compatible server URL.")] = None,
    memory: Annotated[Path | None, typer.Option(help="Skill memory folder.")] = None,
    no_memory: Annotated[bool, typer.Option("--no-memory", help="Do not use memory.")] = False,
    no_monitor: Annotated[bool, typer.Option("--no-monitor", help="Planner only.")] = False,
    trials: Annotated[int, typer.Option(help="Trials (fresh seeded scene each).")] = 3,
    seed: SeedOpt = 0,
    max_skills: Annotated[int, typer.Option(help="Skill executions per trial.")] = 8,
    out_dir: Annotated[Path | None, typer.Option("--out", help="Trace folder.")] = None,
    record: Annotated[Path | None, typer.Option(help="Record model calls to this file.")] = None,
    replay: Annotated[Path | None, typer.Option(help="Replay model calls from this file.")] = None,
    max_calls: Annotated[int | None, typer.Option(help="Stop after this many model calls.")] = None,
    max_tokens: Annotated[int | None, typer.Option(help="Stop after this many tokens.")] = None,
    set_state: Annotated[
        list[str] | None,
        typer.Option("--set", help="Initial state after each reset: drawer=0.22, led=on."),
    ] = None,
    as_json: JsonOpt = False,
) -> None:
    """Run MARS: the planner proposes skills, the executor runs them, the monitor judges and
    refines, successful skills go to memory. The oracle (--task) only scores."""
    from mars_skills.loop import LoopConfig, run_loop
    from mars_skills.memory import SkillMemory, default_memory_dir
    from mars_skills.sim.session import SimSession
    from mars_skills.sim.tasks import get_task
    from mars_skills.trace import Trace

    session = SimSession(scene, robot=robot)
    _apply_initial(session, set_state or [])
    oracle = get_task(session.scene.name, task) if task else None
    trace = Trace(out_dir)
    p, m, meter = _agents(
        agents, planner, monitor, base_url, record, replay, max_calls, max_tokens, seed, trace
    )
    mem = None if no_memory else SkillMemory(memory or default_memory_dir())
    config = LoopConfig(trials=trials, max_skills=max_skills, seed=seed)
    with Progress(transient=True, disable=as_json) as bar:
        job = bar.add_task("trials", total=trials)

        def progress(trial: int, step: int, elapsed: float) -> None:
            bar.update(
                job,
                completed=trial,
                description=f"trial {trial + 1}/{trials}, skill {step + 1}, {elapsed:.0f} s",
            )

        result = run_loop(
            session,
            instruction,
            p,
            None if no_monitor else m,
            config,
            task=oracle,
            memory=mem,
            trace=trace,
            progress=progress,
        )
    session.close()
    if meter is not None:
        result.model_calls, result.tokens, result.cost_usd = meter.totals()
    summary = result.summary()
    summary["memory"] = None if mem is None else str(mem.root)
    summary["out"] = None if out_dir is None else str(out_dir)
    trace.write_json("summary.json", summary)
    if as_json:
        print_json(summary)
        return
    t = Table(
        "trial",
        "seed",
        "skills",
        "success",
        "stop",
        title=f"{instruction!r} on {summary['robot']} in {summary['scene']}",
    )
    for row in summary["per_trial"]:
        ok = "-" if oracle is None else ("[green]yes[/]" if row["success"] else "[red]no[/]")
        t.add_row(str(row["trial"]), str(row["seed"]), str(row["skills"]), ok, row["stop"])
    out.print(t)
    if oracle is not None:
        out.print(
            f"S_R {100 * summary['S_R']:.0f}%  T_S {summary['T_S']}  "
            f"skills {summary['skills_executed']}  wall {summary['wall_s']:.1f} s"
        )
    if out_dir is not None:
        out.print(f"trace: {out_dir}/ (mars report {out_dir})")


@user_errors
def report(
    run_dir: Annotated[Path, typer.Argument(help="A folder written by `mars run --out`.")],
    html_out: Annotated[Path | None, typer.Option("--html", help="Where to write.")] = None,
) -> None:
    """Write one self-contained HTML page of a run (timeline, images, skills, verdicts)."""
    from mars_skills.report import write_report

    out.print(f"report: {write_report(run_dir, html_out)}")


@user_errors
def eval_table2(
    trials: Annotated[int, typer.Option(help="Trials per (task, variant, seed).")] = 10,
    seeds: Annotated[str, typer.Option(help="Comma-separated base seeds.")] = "0,100,200",
    variants: Annotated[str, typer.Option(help="mars,no_monitor,no_memory,planner_only")] = (
        "mars,no_monitor,no_memory,planner_only"
    ),
    task: Annotated[list[str] | None, typer.Option(help="Only these tasks.")] = None,
    workers: Annotated[int, typer.Option(help="Worker processes.")] = 1,
    max_skills: Annotated[int, typer.Option(help="Skill executions per trial.")] = 8,
    as_json: JsonOpt = False,
) -> None:
    """The paper's Table II/III protocol: S_R and T_S per task and agent variant, each from an
    empty memory (offline agents: our figures, not the paper's)."""
    from mars_skills.errors import MarsError
    from mars_skills.eval import table2

    names = tuple(v.strip() for v in variants.split(",") if v.strip())
    bad = [v for v in names if v not in table2.VARIANTS]
    if bad:
        raise MarsError(f"unknown variant {bad[0]!r}; valid: {', '.join(table2.VARIANTS)}")
    try:
        seed_list = tuple(int(s) for s in seeds.split(","))
    except ValueError:
        raise MarsError(f"--seeds {seeds!r}: write integers separated by commas") from None
    result = table2.run(trials, seed_list, names, workers, max_skills, task)
    if as_json:
        print_json(result)
        return
    t = Table(
        "task",
        "robot",
        *[f"{v} T_S / S_R" for v in names],
        title=f"Table II protocol, {trials} trials × seeds {list(seed_list)} (offline agents)",
    )
    for name in dict.fromkeys(r["task"] for r in result["table"]):
        rows = {r["variant"]: r for r in result["table"] if r["task"] == name}
        robot = next(iter(rows.values()))["robot"]
        t.add_row(
            name, robot, *[f"{rows[v]['T_S']:.1f} / {100 * rows[v]['S_R']:.0f}%" for v in names]
        )
    t.add_row(
        "Mean",
        "",
        *[f"{result['mean'][v]['T_S']:.2f} / {100 * result['mean'][v]['S_R']:.0f}%" for v in names],
    )
    out.print(t)
