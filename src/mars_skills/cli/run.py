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
    oracle = get_task(session.scene.name, task) if task else None
    trace = Trace(out_dir)
    p, m, meter = _agents(
        agents, planner, monitor, base_url, record, replay, max_calls, max_tokens, seed, trace
    )
    mem = None if no_memory else SkillMemory(memory or default_memory_dir())
    config = LoopConfig(trials=trials, max_skills=max_skills, seed=seed, use_monitor=not no_monitor)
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
