"""The paper's Table II/III protocol on our simulator: S_R and T_S per task and agent variant.

Variants: "mars" (planner + monitor + memory), "no_monitor" (planner + memory: the planner's
skills are judged by the executor's own status and nothing is refined), "no_memory" (planner +
monitor, memory off), "planner_only". Each (task, variant, seed) starts from an EMPTY memory
and runs `trials` trials with scene seeds seed, seed+1, …; memory persists across those trials.
The agents are the offline ones unless `agents` names a model. These figures are ours, from
rule-based agents in MuJoCo — not the paper's GPT-4o numbers.

With `words` (see `mars_skills.eval.renamed`) the rows run on renamed copies of their scenes,
with renamed instructions and tasks; `compare` runs both and counts, per row, the successful
trials the renaming gained or lost (an agent that depends on no name loses none).
"""

from __future__ import annotations

import statistics
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from mars_skills.errors import MarsError, UnknownNameError
from mars_skills.eval.cache import digest
from mars_skills.eval.runner import make_runner
from mars_skills.sensing import Sensing, perceived_with

VARIANTS = ("mars", "no_monitor", "no_memory", "planner_only")


@dataclass(frozen=True)
class Row:
    name: str
    instruction: str
    scene: str
    robot: str
    task: str


TABLE_II = (
    Row("Open Drawer", "open the drawer", "calvin", "ur10e", "open_drawer"),
    Row("Close Drawer", "close the drawer", "calvin", "ur10", "close_drawer"),
    Row("Move Slider", "move the sliding door to the left", "calvin", "ur10e", "move_slider_left"),
    Row("Press Button", "press the button to turn on the LED", "calvin", "ur10e", "turn_on_led"),
    Row(
        "Pick and Place Cube",
        "put the cube on the green pad",
        "tabletop",
        "ur10",
        "pick_place_cube",
    ),
    Row(
        "Pick and Place Cup in Basket",
        "put the cup into the basket",
        "tabletop",
        "ur10",
        "cup_in_basket",
    ),
    Row(
        "Pick and Place Concave Box",
        "put the concave box into the basket",
        "tabletop",
        "rebel",
        "concave_box_in_basket",
    ),
    Row("Pick and Place Cup", "put the cup into the basket", "tabletop", "rebel", "cup_in_basket"),
)


def check_tasks(tasks: list[str]) -> None:
    """UnknownNameError for a name that is neither a row's task id nor its row name."""
    valid = [r.task for r in TABLE_II] + [r.name for r in TABLE_II]
    for name in tasks:
        if name not in valid:
            raise UnknownNameError("Table II task", name, dict.fromkeys(r.task for r in TABLE_II))


def select(tasks: list[str] | None = None) -> list[Row]:
    """The rows named by task id or row name (all for none); UnknownNameError for others."""
    check_tasks(tasks or [])
    return [r for r in TABLE_II if not tasks or r.task in tasks or r.name in tasks]


def run_one(
    row: Row,
    variant: str,
    seed: int,
    trials: int,
    max_skills: int,
    sensing: Sensing = Sensing(),  # noqa: B008 (frozen)
) -> dict[str, Any]:
    """One (task, variant, seed) cell from an empty memory (runs in a worker process)."""
    from mars_skills.agents.offline import OfflineMonitor, OfflinePlanner
    from mars_skills.backends.sim import SimSession
    from mars_skills.loop import LoopConfig, run_loop
    from mars_skills.memory import SkillMemory
    from mars_skills.sim.tasks import get_task

    session = SimSession(row.scene, robot=row.robot, **sensing.session_kwargs())
    task = get_task(session.scene, row.task, row.robot)
    session.set_start(task)  # the state the scene file declares the task starts from
    use_monitor = variant in ("mars", "no_memory")
    use_memory = variant in ("mars", "no_monitor")
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        memory = SkillMemory(Path(tmp) / "memory") if use_memory else None
        result = run_loop(
            session,
            row.instruction,
            OfflinePlanner(),
            OfflineMonitor(seed=seed) if use_monitor else None,
            LoopConfig(trials=trials, max_skills=max_skills, seed=seed),
            task=task,
            memory=memory,
        )
    session.close()
    s = result.summary()
    return {
        "task": row.name,
        "robot": row.robot,
        "variant": variant,
        "seed": seed,
        "S_R": s["S_R"],
        "T_S": s["T_S"],
        "skills": s["skills_executed"],
        "monitor_accuracy": s["monitor_accuracy"],  # None for the variants without a monitor
        "perception": s["perception"],
        "monitor_verdicts": len(result.judgements),
        "monitor_agreed": sum(said == truth for said, truth in result.judgements),
        "per_trial_success": [t["success"] for t in s["per_trial"]],  # the oracle's, in order
        "wall_s": time.perf_counter() - t0,
    }


def renamed_rows(
    rows: list[Row], words: Mapping[str, Mapping[str, str]], folder: Path
) -> list[Row]:
    """The rows on renamed copies of their scenes (written into `folder`): the same row names
    and robots, the instructions and task names in the copies' words. Raises MarsError when
    `words` has no entry for a row's scene."""
    from mars_skills.eval.renamed import RenamedScene, write_renamed

    copies: dict[str, RenamedScene] = {}
    out = []
    for r in rows:
        if r.scene not in words:
            raise MarsError(
                f"the words name no scene {r.scene!r}; they name: {', '.join(sorted(words))}"
            )
        if r.scene not in copies:
            copies[r.scene] = write_renamed(r.scene, words[r.scene], folder)
        c = copies[r.scene]
        out.append(
            replace(
                r, instruction=c.instruction(r.instruction), scene=str(c.path), task=c.task(r.task)
            )
        )
    return out


def run(
    trials: int = 10,
    seeds: tuple[int, ...] = (0, 100, 200),
    variants: tuple[str, ...] = VARIANTS,
    workers: int = 1,
    max_skills: int = 8,
    tasks: list[str] | None = None,
    words: Mapping[str, Mapping[str, str]] | None = None,
    sensing: Sensing = Sensing(),  # noqa: B008 (frozen)
    ray: str | None = None,
    cache_dir: Path | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """The table (see the module's docstring); with `words`, on renamed copies of the scenes;
    perception as `sensing` says. The cells run on `make_runner(workers, ray=ray,
    cache_dir=cache_dir, progress=progress)`; with a cache, the renamed copies are kept in it
    too (under `renamed/`), so a rerun finds its cells again."""
    rows = select(tasks)
    runner = make_runner(workers, ray=ray, cache_dir=cache_dir, progress=progress)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        if words is not None:
            kept = cache_dir / "renamed" / digest(words)[:16] if cache_dir else None
            rows = renamed_rows(rows, words, kept or Path(tmp))
        jobs = [
            (r, v, s, trials, max_skills, sensing) for r in rows for v in variants for s in seeds
        ]
        label = "table2 (renamed)" if words is not None else "table2"
        cells = runner.map(run_one, jobs, label=label)
    table = []
    for r in rows:
        for v in variants:
            mine = [c for c in cells if c["task"] == r.name and c["variant"] == v]
            verdicts = sum(c["monitor_verdicts"] for c in mine)
            table.append(
                {
                    "task": r.name,
                    "robot": r.robot,
                    "variant": v,
                    "seeds": len(mine),
                    "S_R": statistics.mean(c["S_R"] for c in mine),
                    "T_S": statistics.mean(c["T_S"] for c in mine),
                    # pooled over every verdict of every seed; None without a monitor
                    "monitor_accuracy": (
                        sum(c["monitor_agreed"] for c in mine) / verdicts if verdicts else None
                    ),
                }
            )
    means = {
        v: {
            "S_R": statistics.mean(t["S_R"] for t in table if t["variant"] == v),
            "T_S": statistics.mean(t["T_S"] for t in table if t["variant"] == v),
        }
        for v in variants
    }
    return {
        "benchmark": "table2",
        "agents": "offline (rule-based, not a language model)",
        "perception": perceived_with([c["perception"] for c in cells], sensing),
        "trials": trials,
        "seeds": list(seeds),
        "renamed": words is not None,
        "rows": [
            {
                "task": r.name,
                "instruction": r.instruction,
                "scene": Path(r.scene).stem,
                "task_id": r.task,
            }
            for r in rows
        ],
        "table": table,
        "mean": means,
        "cells": cells,
        "wall_s": time.perf_counter() - t0,
    }


def compare(
    words: Mapping[str, Mapping[str, str]],
    trials: int = 10,
    seeds: tuple[int, ...] = (0, 100, 200),
    variants: tuple[str, ...] = VARIANTS,
    workers: int = 1,
    max_skills: int = 8,
    tasks: list[str] | None = None,
    sensing: Sensing = Sensing(),  # noqa: B008 (frozen)
    ray: str | None = None,
    cache_dir: Path | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """The table on the original scenes and on renamed copies, same seeds: per (row, variant)
    the successful trials of each (over every seed) and `difference` = renamed − original.
    `within_one` says whether every row differs by at most one trial. Runner options as
    `run`'s."""
    original, renamed = (
        run(
            trials,
            seeds,
            variants,
            workers,
            max_skills,
            tasks,
            w,
            sensing,
            ray,
            cache_dir,
            progress,
        )
        for w in (None, words)
    )

    def successes(result: dict[str, Any], task: str, variant: str) -> list[bool | None]:
        mine = [c for c in result["cells"] if c["task"] == task and c["variant"] == variant]
        return [ok for c in sorted(mine, key=lambda c: c["seed"]) for ok in c["per_trial_success"]]

    table = []
    for t in original["table"]:
        a = successes(original, t["task"], t["variant"])
        b = successes(renamed, t["task"], t["variant"])
        table.append(
            {
                "task": t["task"],
                "robot": t["robot"],
                "variant": t["variant"],
                "trials": len(a),
                "original": a.count(True),
                "renamed": b.count(True),
                "difference": b.count(True) - a.count(True),
                "same_trials": a == b,  # every trial had the same outcome
            }
        )
    return {
        "benchmark": "table2-renamed",
        "agents": original["agents"],
        "perception": original["perception"],
        "trials": trials,
        "seeds": list(seeds),
        "rows": [
            {"task": o["task"], "original": o, "renamed": r}
            for o, r in zip(original["rows"], renamed["rows"], strict=True)
        ],
        "table": table,
        "within_one": all(abs(t["difference"]) <= 1 for t in table),
        "original": original,
        "renamed": renamed,
        "wall_s": original["wall_s"] + renamed["wall_s"],
    }
