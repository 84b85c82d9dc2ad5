"""The novel-object benchmark: the MARS loop on objects no shipped scene has.

Each scene file of the folder (default `examples/scenes/novel`) is the tabletop's furniture
(table, basket, target pad) with one new free object, and declares three tasks for it:
`<object>_in_basket`, `<object>_on_pad` and `lift_<object>`. One cell is (object, robot, task,
memory, seed): the MARS loop with the offline agents (`OfflinePlanner`, `OfflineMonitor(seed)`)
over `trials` trials with scene seeds seed, seed+1, …, memory persisting across them, from

- "empty": an empty skill memory, or
- "transfer": a copy of a memory that first learned the paper's cup and concave box on that
  robot (the tabletop's `cup_in_basket` and `concave_box_in_basket`, each until a trial
  succeeds or `TRANSFER_TRIALS` trials have run), learned once per robot and copied per cell.

Reported per cell: S_R, T_S, skills executed and skills per success, the grasp candidates
perception offered at the first trial's scene, and each trial's stop reason. These figures
come from rule-based agents in MuJoCo, with the perception `sensing` names (default: the sim
segmenter, no sensor noise); the JSON's `perception` says which.
"""

from __future__ import annotations

import shutil
import statistics
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from mars_skills.errors import MarsError, UnknownNameError
from mars_skills.eval.cache import CellCache, digest
from mars_skills.eval.runner import make_runner
from mars_skills.sensing import Sensing, perceived_with

MemoryStart = Literal["empty", "transfer"]
MEMORIES: tuple[MemoryStart, ...] = ("empty", "transfer")
ROBOTS = ("ur10", "ur10e", "rebel")
DEFAULT_SCENES = Path("examples/scenes/novel")
# task key -> (the scene file's task name, the instruction), from the object's name and label
TASKS: dict[str, tuple[str, str]] = {
    "into_basket": ("{name}_in_basket", "put the {label} into the basket"),
    "onto_pad": ("{name}_on_pad", "put the {label} on the target pad"),
    "lift": ("lift_{name}", "lift the {label}"),
}
# what the transfer memory learns first: the paper's tabletop objects (Table II phrasings)
TRANSFER_TASKS = (
    ("cup_in_basket", "put the cup into the basket"),
    ("concave_box_in_basket", "put the concave box into the basket"),
)
TRANSFER_TRIALS = 3
TRANSFER_SEED = 0
AGENTS = "offline (rule-based, not a language model)"


@dataclass(frozen=True)
class NovelObject:
    """One benchmark object: its name in its scene file, its label, and the file."""

    name: str
    label: str
    scene: Path


def discover(folder: Path) -> list[NovelObject]:
    """The objects of every `*.toml` in `folder`, by name: each file's one free object.
    MarsError for a folder without scene files, or a file with no or several free objects or
    without the three benchmark tasks."""
    from mars_skills.sim.scene_loader import load_scene

    files = sorted(folder.glob("*.toml"))
    if not files:
        raise MarsError(
            f"--scenes {folder}: no scene files (*.toml) here; pass the folder of the "
            f"novel-object scenes ({DEFAULT_SCENES} in the repository)"
        )
    out = []
    for path in files:
        spec = load_scene(str(path))
        free = [o for o in spec.objects if o.free]
        if len(free) != 1:
            raise MarsError(
                f"{path}: a novel-object scene has exactly one free object, got {len(free)}"
            )
        obj = NovelObject(free[0].name, free[0].label or free[0].name, path)
        declared = {t.name for t in spec.tasks}
        missing = [t for t, _ in (task_of(obj, k) for k in TASKS) if t not in declared]
        if missing:
            raise MarsError(f"{path}: missing the benchmark task(s) {', '.join(missing)}")
        out.append(obj)
    return out


def task_of(obj: NovelObject, key: str) -> tuple[str, str]:
    """(scene task name, instruction) of task `key` for `obj`."""
    name, instruction = TASKS[key]
    return name.format(name=obj.name), instruction.format(label=obj.label)


def pick(objects: list[NovelObject], names: list[str] | None) -> list[NovelObject]:
    """`objects` restricted to `names` (in the order given); UnknownNameError for a name that
    is none of them."""
    if not names:
        return objects
    by_name = {o.name: o for o in objects}
    for n in names:
        if n not in by_name:
            raise UnknownNameError("novel object", n, by_name)
    return [by_name[n] for n in dict.fromkeys(names)]


def learn_transfer(
    robot: str,
    memory_dir: Path,
    max_skills: int,
    sensing: Sensing = Sensing(),  # noqa: B008 (frozen)
) -> dict[str, Any]:
    """Fill `memory_dir` (emptied first) with what `robot` learns on the paper's cup and
    concave box (runs in a worker process); per task, the trials it took and whether one
    succeeded."""
    from mars_skills.agents.offline import OfflineMonitor, OfflinePlanner
    from mars_skills.backends.sim import SimSession
    from mars_skills.loop import LoopConfig, run_loop
    from mars_skills.memory import SkillMemory
    from mars_skills.sim.tasks import get_task

    shutil.rmtree(memory_dir, ignore_errors=True)  # a rerun after a kill starts afresh
    memory = SkillMemory(memory_dir)
    learned = []
    with SimSession("tabletop", robot=robot, **sensing.session_kwargs()) as session:
        for task_name, instruction in TRANSFER_TASKS:
            task = get_task(session.scene, task_name, robot)
            session.set_start(task)
            planner, monitor = OfflinePlanner(), OfflineMonitor(seed=TRANSFER_SEED)
            trials, skills, success = 0, 0, False
            while trials < TRANSFER_TRIALS and not success:
                config = LoopConfig(trials=1, max_skills=max_skills, seed=TRANSFER_SEED + trials)
                r = run_loop(
                    session, instruction, planner, monitor, config, task=task, memory=memory
                )
                trials += 1
                skills += r.trials[0].skills_executed
                success = bool(r.trials[0].success)
            learned.append(
                {"task": task_name, "trials": trials, "skills": skills, "success": success}
            )
    memory_dir.mkdir(parents=True, exist_ok=True)  # an empty memory if nothing was learned
    return {"robot": robot, "learned": learned, "records": len(memory.list().records)}


def _grasps(session: Any, obj: str, seed: int) -> dict[str, str]:
    """The grasp candidates perception offers for `obj` after `session.reset(seed)`: name ->
    "ok" or why not (empty when the object is not seen)."""
    session.reset(seed)
    node = session.graph().node(obj)
    if node is None:
        return {}
    return {g.name: "ok" if g.score > 0 else g.reason for g in node.grasps}


def run_cell(
    obj: NovelObject,
    robot: str,
    key: str,
    memory: MemoryStart,
    seed: int,
    trials: int,
    max_skills: int,
    memory_src: Path | None,
    out_dir: Path | None,
    sensing: Sensing = Sensing(),  # noqa: B008 (frozen)
) -> dict[str, Any]:
    """One (object, robot, task, memory, seed) cell (runs in a worker process)."""
    from mars_skills.agents.offline import OfflineMonitor, OfflinePlanner
    from mars_skills.backends.sim import SimSession
    from mars_skills.loop import LoopConfig, run_loop
    from mars_skills.memory import SkillMemory
    from mars_skills.sim.tasks import get_task
    from mars_skills.trace import Trace

    task_name, instruction = task_of(obj, key)
    t0 = time.perf_counter()
    with (
        SimSession(obj.scene, robot=robot, **sensing.session_kwargs()) as session,
        tempfile.TemporaryDirectory() as tmp,
    ):
        task = get_task(session.scene, task_name, robot)
        session.set_start(task)
        grasps = _grasps(session, obj.name, seed)
        mem_dir = Path(tmp) / "memory"
        if memory == "transfer":
            assert memory_src is not None
            shutil.copytree(memory_src, mem_dir)
        result = run_loop(
            session,
            instruction,
            OfflinePlanner(),
            OfflineMonitor(seed=seed),
            LoopConfig(trials=trials, max_skills=max_skills, seed=seed),
            task=task,
            memory=SkillMemory(mem_dir),
            trace=Trace(out_dir) if out_dir is not None else None,
        )
    s = result.summary()
    successes = sum(bool(t.success) for t in result.trials)
    return {
        "object": obj.name,
        "robot": robot,
        "task": key,
        "perception": s["perception"],
        "memory": memory,
        "seed": seed,
        "instruction": instruction,
        "S_R": s["S_R"],
        "T_S": s["T_S"],
        "successes": successes,
        "skills": s["skills_executed"],
        "skills_per_success": s["skills_executed"] / successes if successes else None,
        "monitor_accuracy": s["monitor_accuracy"],
        "grasps": grasps,
        "trials": [
            {"seed": t["seed"], "success": t["success"], "skills": t["skills"], "stop": t["stop"]}
            for t in s["per_trial"]
        ],
        "error": s["error"],
        "wall_s": round(time.perf_counter() - t0, 2),
    }


def _pooled(cells: list[dict[str, Any]]) -> dict[str, Any]:
    """S_R and T_S averaged over `cells`, skills per success pooled (all skills over all
    successes; None without a success)."""
    successes = sum(c["successes"] for c in cells)
    return {
        "S_R": statistics.mean(c["S_R"] for c in cells),
        "T_S": statistics.mean(c["T_S"] for c in cells),
        "skills_per_success": sum(c["skills"] for c in cells) / successes if successes else None,
        "cells": len(cells),
    }


def run(
    objects: list[str] | None = None,
    robots: tuple[str, ...] = ("ur10e",),
    tasks: tuple[str, ...] = tuple(TASKS),
    trials: int = 5,
    seeds: tuple[int, ...] = (0,),
    workers: int = 1,
    memories: tuple[MemoryStart, ...] = MEMORIES,
    max_skills: int = 8,
    scenes: Path = DEFAULT_SCENES,
    out_dir: Path | None = None,
    sensing: Sensing = Sensing(),  # noqa: B008 (frozen)
    ray: str | None = None,
    cache_dir: Path | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """The benchmark over every (object, robot, task, memory, seed); see the module docstring.
    `out_dir`: a trace folder per cell, `<object>-<robot>-<task>-<memory>-s<seed>`. The cells
    run on `make_runner(workers, ray=ray, cache_dir=cache_dir, progress=progress)`; with a
    cache, the transfer memories are kept in it too (under `transfer/`)."""
    chosen = pick(discover(scenes), objects)
    runner = make_runner(workers, ray=ray, cache_dir=cache_dir, progress=progress)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        kept = cache_dir / "transfer" if cache_dir is not None else Path(tmp)
        sources = {r: kept / f"{r}-{digest((r, max_skills, sensing))[:16]}" for r in robots}
        transfer: list[dict[str, Any]] = []
        if "transfer" in memories:
            learn = [(r, sources[r], max_skills, sensing) for r in robots]
            for job in learn:
                if cache_dir is not None and not job[1].is_dir():  # deleted: learn it again
                    CellCache(cache_dir).forget(learn_transfer, job)
            transfer = runner.map(learn_transfer, learn, label="novel: transfer memories")
        jobs = [
            (
                o,
                r,
                k,
                m,
                s,
                trials,
                max_skills,
                sources[r] if m == "transfer" else None,
                None if out_dir is None else out_dir / f"{o.name}-{r}-{k}-{m}-s{s}",
                sensing,
            )
            for o in chosen
            for r in robots
            for k in tasks
            for m in memories
            for s in seeds
        ]
        cells = runner.map(run_cell, jobs, label="novel")
    table = []
    for o in chosen:
        for r in robots:
            for k in tasks:
                for m in memories:
                    mine = [
                        c
                        for c in cells
                        if (c["object"], c["robot"], c["task"], c["memory"]) == (o.name, r, k, m)
                    ]
                    table.append(
                        {"object": o.name, "robot": r, "task": k, "memory": m} | _pooled(mine)
                    )
    return {
        "benchmark": "novel",
        "agents": AGENTS,
        "perception": perceived_with([c["perception"] for c in cells], sensing),
        "trials": trials,
        "seeds": list(seeds),
        "max_skills": max_skills,
        "objects": [{"name": o.name, "label": o.label, "scene": str(o.scene)} for o in chosen],
        "robots": list(robots),
        "tasks": list(tasks),
        "transfer": transfer,
        "table": table,
        "mean": {m: _pooled([c for c in cells if c["memory"] == m]) for m in memories},
        "mean_by_robot": {
            m: {
                r: _pooled([c for c in cells if (c["memory"], c["robot"]) == (m, r)])
                for r in robots
            }
            for m in memories
        },
        "cells": cells,
        "wall_s": round(time.perf_counter() - t0, 2),
    }
