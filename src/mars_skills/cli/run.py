"""`mars run "INSTRUCTION"`: the MARS loop (Algorithm 1) over trials, and `mars report DIR`."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.markup import escape
from rich.progress import Progress
from rich.table import Table
from rich.text import Text

from mars_skills.cli.common import (
    CacheOpt,
    JsonOpt,
    NoiseOpt,
    RayOpt,
    RobotOpt,
    SeedOpt,
    SegmenterChoice,
    SegmenterOpt,
    WorkersOpt,
    check_instruction,
    out,
    parse_seeds,
    print_json,
    sensing,
    user_errors,
)
from mars_skills.errors import MarsError


@dataclass(frozen=True)
class AgentChoice:
    """The agents `mars run` flags name: specs, each agent's server URL (so where its key
    goes), record/replay cassettes and the model budget. `from_flags` checks them all before
    any work starts; `build` makes the agents."""

    specs: dict[str, str]  # role ("planner", "monitor") -> spec
    urls: dict[str, str | None]  # role -> base URL for `make_client` (None: spec/provider's)
    record: Path | None = None
    replay: Path | None = None
    max_calls: int | None = None
    max_tokens: int | None = None

    @classmethod
    def from_flags(
        cls,
        agents: str,
        planner: str | None,
        monitor: str | None,
        base_url: str | None,
        planner_url: str | None,
        monitor_url: str | None,
        **rest: Any,
    ) -> AgentChoice:
        """Each agent's server follows `llm.factory.agent_base_urls`: --planner-url /
        --monitor-url or the spec's @URL, else --base-url for openai: agents only, else the
        provider's default host. One-line MarsError for a spec or URL that does not fit."""
        from mars_skills.llm.factory import agent_base_urls, parse_spec

        specs = {"planner": planner or agents, "monitor": monitor or agents}
        for spec in specs.values():
            parse_spec(spec)
        urls = agent_base_urls(specs, {"planner": planner_url, "monitor": monitor_url}, base_url)
        if rest.get("record") is not None and rest.get("replay") is not None:
            raise MarsError("give --record FILE or --replay FILE, not both")
        return cls(specs, urls, **rest)

    def build(self, seed: int, trace: Any) -> tuple[Any, Any, Any]:
        """(planner, monitor, usage meter or None when no agent uses a model)."""
        from mars_skills.agents.offline import OfflineMonitor, OfflinePlanner
        from mars_skills.llm.factory import parse_spec

        meter: Any = None

        def model_agent(cls: Any, role: str) -> Any:
            nonlocal meter
            from mars_skills.agents.llm_agents import make_meter

            meter = meter or make_meter(self.max_calls, self.max_tokens)
            return cls.from_spec(
                self.specs[role],
                base_url=self.urls[role],
                record=self.record,
                replay=self.replay,
                meter=meter,
                trace=trace,
            )

        if parse_spec(self.specs["planner"]).provider == "offline":
            p: Any = OfflinePlanner()
        else:
            from mars_skills.agents.llm_agents import LLMPlanner

            p = model_agent(LLMPlanner, "planner")
        if parse_spec(self.specs["monitor"]).provider == "offline":
            m: Any = OfflineMonitor(seed=seed)
        else:
            from mars_skills.agents.llm_agents import LLMMonitor

            m = model_agent(LLMMonitor, "monitor")
        return p, m, meter


def _apply_initial(session: Any, items: list[str]) -> None:
    """--set NAME=VALUE: a jointed object's displacement (m/rad, within its range) or an
    indicator on/off; it replaces the task's start value of the same name."""
    from mars_skills.errors import UnknownNameError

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
                x = float(value)
            except ValueError:
                raise MarsError(f"--set {item!r}: {value!r} is not a number") from None
            lo, hi = session.world.articulation_range(name)
            if not lo <= x <= hi:
                unit = session.world.articulation_unit(name)
                raise MarsError(
                    f"--set {item!r}: {name} moves from {lo:g} to {hi:g} {unit}; "
                    f"{value} is outside that range"
                )
            session.initial_articulations[name] = x
        else:
            raise UnknownNameError("jointed object or indicator", name, [*joints, *lights])


def _check_link_flags(
    backend: str | None, camera: str | None, segmenter: SegmenterChoice | None, noise: str | None
) -> None:
    """--backend and --camera come together; perception over links is id-free and the noise
    is the camera's own."""
    if backend is None or camera is None:
        raise MarsError(
            "--backend and --camera go together: the arm's link (cri://HOST:PORT) and the "
            "camera's (tcp://HOST:PORT)"
        )
    if segmenter == SegmenterChoice.sim:
        raise MarsError(
            "--segmenter sim needs the simulator's object ids; over --backend perception is "
            "always geometric (leave --segmenter out)"
        )
    if noise is not None:
        raise MarsError(
            "--noise applies to simulated cameras; a lab's cameras have their own "
            "(`mars lab serve --noise`)"
        )


def _open_session(
    scene: str | None, robot: str | None, sense: Any, backend: str | None, camera: str | None
) -> Any:
    """The simulator, or (with --backend) the arm and cameras over their links."""
    if backend is None:
        from mars_skills.backends.sim import SimSession

        return SimSession(scene or "tabletop", robot=robot, **sense.session_kwargs())
    from mars_skills.backends.remote import RemoteBackend
    from mars_skills.errors import LinkLost
    from mars_skills.sim.scene_loader import load_scene

    assert camera is not None  # _check_link_flags
    if robot is None:
        raise MarsError("--backend needs --robot (the arm behind the link, e.g. --robot rebel)")
    try:
        return RemoteBackend(backend, camera, robot, load_scene(scene) if scene else None)
    except LinkLost as e:
        raise MarsError(f"cannot start the run over the links: {e}") from None


def _parse_set(items: list[str]) -> dict[str, float | bool]:
    """--set NAME=VALUE for a lab (which checks names and ranges): on/off or a number."""
    values: dict[str, float | bool] = {}
    for item in items:
        name, eq, value = item.partition("=")
        if not eq:
            raise MarsError(f"--set {item!r}: write NAME=VALUE, e.g. drawer=0.22 or led=on")
        if value.lower() in ("on", "off", "true", "false"):
            values[name] = value.lower() in ("on", "true")
            continue
        try:
            values[name] = float(value)
        except ValueError:
            raise MarsError(f"--set {item!r}: {value!r} is not a number or on/off") from None
    return values


@user_errors
def run(
    instruction: Annotated[str, typer.Argument(help="What the robot should do.")],
    scene: Annotated[
        str | None,
        typer.Option(
            "--scene",
            "-s",
            help="Scene name or .toml file (default: tabletop; over --backend, the lab's).",
        ),
    ] = None,
    robot: RobotOpt = None,
    task: Annotated[str | None, typer.Option(help="Score trials with this task's oracle.")] = None,
    agents: Annotated[
        str, typer.Option(help="offline | openai:MODEL[@URL] | anthropic:MODEL[@URL]")
    ] = "offline",
    planner: Annotated[str | None, typer.Option(help="Planner spec (overrides --agents).")] = None,
    monitor: Annotated[str | None, typer.Option(help="Monitor spec (overrides --agents).")] = None,
    base_url: Annotated[
        str | None,
        typer.Option(help="OpenAI-compatible server URL, for openai: agents only (e.g. Ollama)."),
    ] = None,
    planner_url: Annotated[
        str | None, typer.Option(help="The planner's server URL (its key goes there).")
    ] = None,
    monitor_url: Annotated[
        str | None, typer.Option(help="The monitor's server URL (its key goes there).")
    ] = None,
    memory: Annotated[Path | None, typer.Option(help="Skill memory folder.")] = None,
    no_memory: Annotated[bool, typer.Option("--no-memory", help="Do not use memory.")] = False,
    no_monitor: Annotated[bool, typer.Option("--no-monitor", help="Planner only.")] = False,
    trials: Annotated[int, typer.Option(min=1, help="Trials (fresh seeded scene each).")] = 3,
    seed: SeedOpt = 0,
    max_skills: Annotated[int, typer.Option(min=1, help="Skill executions per trial.")] = 8,
    out_dir: Annotated[
        Path | None, typer.Option("--out", help="Trace folder (new or empty).")
    ] = None,
    overwrite: Annotated[
        bool, typer.Option("--overwrite", help="Replace the trace already in --out.")
    ] = False,
    record: Annotated[Path | None, typer.Option(help="Record model calls to this file.")] = None,
    replay: Annotated[Path | None, typer.Option(help="Replay model calls from this file.")] = None,
    max_calls: Annotated[int | None, typer.Option(help="Stop after this many model calls.")] = None,
    max_tokens: Annotated[int | None, typer.Option(help="Stop after this many tokens.")] = None,
    set_state: Annotated[
        list[str] | None,
        typer.Option(
            "--set",
            help="Initial state after each reset (over the task's start): drawer=0.22, led=on.",
        ),
    ] = None,
    segmenter: Annotated[
        SegmenterChoice | None,
        typer.Option(
            help="sim: the renderer's object ids (no real camera has them); geometric: no ids, "
            "planes + clusters matched to the scene file's objects (default: sim; over "
            "--backend always geometric)."
        ),
    ] = None,
    noise: NoiseOpt = None,
    backend: Annotated[
        str | None,
        typer.Option(
            help="Drive a real or lab arm over its protocol instead of the simulator: "
            "cri://HOST:PORT (igus ReBeL; `mars lab serve`: cri://127.0.0.1:3921)."
        ),
    ] = None,
    camera: Annotated[
        str | None,
        typer.Option(
            help="With --backend: the RGB-D camera link, tcp://HOST:PORT "
            "(`mars lab serve`: tcp://127.0.0.1:8765)."
        ),
    ] = None,
    as_json: JsonOpt = False,
) -> None:
    """Run MARS: the planner proposes skills, the executor runs them, the monitor judges and
    refines, successful skills go to memory. The oracle (--task) only scores."""
    from mars_skills.backends.sim import SimSession
    from mars_skills.loop import LoopConfig, run_loop
    from mars_skills.memory import SkillMemory, default_memory_dir
    from mars_skills.outputs import check_writable_dir
    from mars_skills.sim.tasks import get_task
    from mars_skills.trace import Trace

    # every check before any work: a refused command leaves nothing on disk
    instruction = check_instruction(instruction)
    if backend is not None or camera is not None:
        _check_link_flags(backend, camera, segmenter, noise)
    sense = sensing(segmenter or SegmenterChoice.sim, noise)
    choice = AgentChoice.from_flags(
        agents,
        planner,
        monitor,
        base_url,
        planner_url,
        monitor_url,
        record=record,
        replay=replay,
        max_calls=max_calls,
        max_tokens=max_tokens,
    )
    trace = Trace(out_dir, overwrite=overwrite)
    mem_dir = None if no_memory else (memory or default_memory_dir())
    if mem_dir is not None:
        check_writable_dir(mem_dir, "--memory")
    config = LoopConfig(trials=trials, max_skills=max_skills, seed=seed)
    with _open_session(scene, robot, sense, backend, camera) as session:
        oracle = get_task(session.scene, task, session.robot.name) if task else None
        if isinstance(session, SimSession):
            if oracle is not None:
                session.set_start(oracle)
            _apply_initial(session, set_state or [])  # --set overrides the task's start
        else:
            if oracle is not None and not session.has_lab:
                raise MarsError(
                    f"--task {task}: the camera server at {camera} has no lab extension to "
                    "score with; run without --task"
                )
            if oracle is not None or set_state:
                session.set_start(oracle, _parse_set(set_state or []))
        p, m, meter = choice.build(seed, trace)
        mem = None if mem_dir is None else SkillMemory(mem_dir)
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
    if meter is not None:
        result.model_calls, result.tokens, result.cost_usd = meter.totals()
    summary = result.summary()
    summary["memory"] = None if mem is None else str(mem.root)
    summary["out"] = None if out_dir is None else str(out_dir)
    trace.write_json("summary.json", summary)
    if as_json:
        print_json(summary)
    else:
        _print_run(summary, out_dir)
    if result.error is not None:
        raise MarsError(f"the run ended early: {result.error}")


def _print_run(summary: dict[str, Any], out_dir: Path | None) -> None:
    """The run's table; every string from the user or a model is shown literally."""
    t = Table(
        "trial",
        "seed",
        "skills",
        "success",
        "stop",
        title=escape(f"{summary['instruction']!r} on {summary['robot']} in {summary['scene']}"),
    )
    for row in summary["per_trial"]:
        ok = {None: Text("unscored"), True: Text("yes", "green"), False: Text("no", "red")}
        t.add_row(
            str(row["trial"]),
            str(row["seed"]),
            str(row["skills"]),
            ok[row["success"]],
            Text(row["stop"]),
        )
    out.print(t)
    scores = (
        "unscored (no --task)"
        if summary["S_R"] is None
        else f"S_R {100 * summary['S_R']:.0f}%  T_S {summary['T_S']}"
    )
    accuracy = summary["monitor_accuracy"]
    judged = "" if accuracy is None else f"  monitor accuracy {100 * accuracy:.0f}%"
    out.print(
        f"{scores}{judged}  skills {summary['skills_executed']}  wall {summary['wall_s']:.1f} s",
        markup=False,
    )
    out.print(f"perception: {summary['perception']['label']}", markup=False, highlight=False)
    if out_dir is not None:
        out.print(f"trace: {out_dir}/ (mars report {out_dir})", markup=False, highlight=False)


@user_errors
def eval_table2(
    trials: Annotated[int, typer.Option(min=1, help="Trials per (task, variant, seed).")] = 10,
    seeds: Annotated[str, typer.Option(help="Comma-separated base seeds (≥ 0).")] = "0,100,200",
    variants: Annotated[str, typer.Option(help="mars,no_monitor,no_memory,planner_only")] = (
        "mars,no_monitor,no_memory,planner_only"
    ),
    task: Annotated[
        list[str] | None, typer.Option(help="Only these tasks (task id or row name).")
    ] = None,
    workers: WorkersOpt = 1,
    max_skills: Annotated[int, typer.Option(min=1, help="Skill executions per trial.")] = 8,
    rename: Annotated[
        Path | None,
        typer.Option(
            help="Run on renamed copies of the scenes: a JSON words file "
            '{"SCENE": {"OLD": "NEW", ...}} (e.g. examples/renamed/rename.json).'
        ),
    ] = None,
    compare: Annotated[
        bool,
        typer.Option(
            "--compare", help="With --rename: run original and renamed, report the differences."
        ),
    ] = False,
    segmenter: SegmenterOpt = SegmenterChoice.sim,
    noise: NoiseOpt = None,
    ray: RayOpt = None,
    cache: CacheOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """The paper's Table II/III protocol: S_R and T_S per task and agent variant, each from an
    empty memory (offline agents: our figures, not the paper's)."""
    from mars_skills.eval import table2
    from mars_skills.eval.renamed import load_words
    from mars_skills.eval.runner import make_runner

    names = tuple(v.strip() for v in variants.split(",") if v.strip())
    if not names:
        raise MarsError(f"--variants {variants!r} names none; valid: {', '.join(table2.VARIANTS)}")
    bad = [v for v in names if v not in table2.VARIANTS]
    if bad:
        raise MarsError(f"unknown variant {bad[0]!r}; valid: {', '.join(table2.VARIANTS)}")
    seed_list = parse_seeds(seeds)
    sense = sensing(segmenter, noise)
    make_runner(workers, ray=ray, cache_dir=cache)  # checks --ray before any work
    table2.check_tasks(task or [])
    try:
        words = None if rename is None else load_words(rename)
    except MarsError as e:
        raise MarsError(f"--rename {e}") from None
    missing = sorted({r.scene for r in table2.select(task)} - set(words or {}))
    if words is not None and missing:
        raise MarsError(
            f"--rename {rename}: no words for scene {missing[0]!r}; it has: {', '.join(words)}"
        )
    if compare:
        if words is None:
            raise MarsError("--compare compares with renamed scenes: give --rename WORDS.json too")
        diff = table2.compare(
            words, trials, seed_list, names, workers, max_skills, task, sense, ray, cache, True
        )
        if as_json:
            print_json(diff)
        else:
            _print_table2_differences(diff)
        return
    result = table2.run(
        trials, seed_list, names, workers, max_skills, task, words, sense, ray, cache, True
    )
    if as_json:
        print_json(result)
        return
    renamed = f", renamed scenes ({rename})" if rename is not None else ""
    t = Table(
        "task",
        "robot",
        *[f"{v} T_S / S_R" for v in names],
        title=f"Table II protocol{renamed}, {trials} trials × seeds {list(seed_list)} "
        f"(offline agents; {sense.label})",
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


def _print_table2_differences(diff: dict[str, Any]) -> None:
    t = Table(
        "task",
        "robot",
        "variant",
        "original",
        "renamed",
        "difference",
        title=f"Table II successful trials, original vs renamed scenes, {diff['trials']} trials × "
        f"seeds {diff['seeds']} (offline agents; {diff['perception']['label']})",
    )
    for r in diff["table"]:
        n = r["trials"]
        t.add_row(
            r["task"],
            r["robot"],
            r["variant"],
            f"{r['original']}/{n}",
            f"{r['renamed']}/{n}",
            f"{r['difference']:+d}",
        )
    out.print(t)
    verdict = "within one trial per row" if diff["within_one"] else "NOT within one trial per row"
    out.print(f"renamed vs original: {verdict}", markup=False, highlight=False)
