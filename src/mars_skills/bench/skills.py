"""`mars bench skills`: run the reference skills on fresh seeds; oracle success per (task, robot).

The cases come from `benchmark.json` in the skills folder (default `examples/skills`): each names
a task, its scene, a skill or plan document, and the robots to run it on. Every document runs
unchanged on every robot listed, which gives the cross-embodiment matrix. Success is the task
oracle's verdict (simulator ground truth, scoring only) after the document ran and the scene
came to rest. Seeds are 0 … trials−1, so runs are reproducible.
"""

from __future__ import annotations

import json
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mars_skills.errors import MarsError
from mars_skills.sensing import Sensing, perceived_with
from mars_skills.sim.framebuffer import one_render_thread

REST_S = 0.5


@dataclass(frozen=True)
class Case:
    """One benchmark case. After each reset the task's declared start is applied, then
    `initial` over it, name by name — {"articulations": {name: value}, "indicators": {name:
    bool}}; `setup`: a document run before the start snapshot (e.g. a block put into the drawer
    before it is lifted out), not scored itself."""

    task: str
    scene: str
    document: str
    robots: tuple[str, ...]
    initial: dict[str, dict[str, Any]] = field(default_factory=dict)
    setup: str | None = None


def load_cases(folder: Path) -> list[Case]:
    """Cases from every `benchmark.json` in `folder` and its subfolders; document paths are
    relative to the benchmark file that names them."""
    files = sorted(folder.glob("**/benchmark.json"))
    if not files:
        raise MarsError(
            f"{folder}: no benchmark.json here or below; pass --skills with the "
            "folder of the reference skills (examples/skills in the repository)"
        )
    return [case for path in files for case in cases_in(path, folder)]


def cases_in(path: Path, folder: Path) -> list[Case]:
    """The cases of one benchmark file; document paths relative to `folder` (an ancestor of
    the file). MarsError (one line) for a file that is not a benchmark file."""
    cases = []
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
        for c in raw["cases"]:
            doc = str((path.parent / c["document"]).relative_to(folder))
            setup = c.get("setup")
            if setup is not None:
                setup = str((path.parent / setup).relative_to(folder))
            initial = c.get("initial", {})
            unknown = set(initial) - {"articulations", "indicators"}
            if unknown:
                raise ValueError(
                    f"unknown initial keys {sorted(unknown)}; valid: articulations, indicators"
                )
            cases.append(Case(c["task"], c["scene"], doc, tuple(c["robots"]), initial, setup))
    except (OSError, RecursionError, json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
        raise MarsError(f"{path}: not a benchmark file ({e})") from None
    return cases


def run_trial(
    folder: str,
    case: Case,
    robot: str,
    seed: int,
    sensing: Sensing = Sensing(),  # noqa: B008 (frozen)
) -> dict[str, Any]:
    """One seeded trial in a fresh session (runs in a worker process)."""
    from mars_skills.backends.sim import SimSession
    from mars_skills.control.report import step_succeeded
    from mars_skills.sim.tasks import get_task
    from mars_skills.skill import Plan, load_document

    doc = load_document(Path(folder) / case.document)
    session = SimSession(case.scene, robot=robot, **sensing.session_kwargs())
    try:
        task = get_task(session.scene, case.task, robot)
        session.set_start(task)  # the case's `initial` overrides the task's start, name by name
        session.initial_articulations.update(case.initial.get("articulations", {}))
        session.initial_indicators.update(case.initial.get("indicators", {}))
        session.reset(seed)
        setup_ok = True
        if case.setup is not None:
            setup_doc = load_document(Path(folder) / case.setup)
            setup_ok = all(
                step_succeeded(s, r)
                for s, r in zip(
                    setup_doc.steps if isinstance(setup_doc, Plan) else (setup_doc,),
                    session.run(setup_doc),
                    strict=False,
                )
            )
        start = session.world.snapshot()
        wall0 = time.perf_counter()
        reports = session.run(doc)
        wall = time.perf_counter() - wall0
        session.world.step(round(REST_S / session.world.timestep_s))
        ok = task.success(start, session.world.snapshot())
        sim_s = sum(r.duration_s for r in reports)
        return {
            "task": case.task,
            "robot": robot,
            "document": case.document,
            "seed": seed,
            "perception": session.sensing.as_dict(),
            "success": ok and setup_ok,
            "setup_ok": setup_ok,
            "statuses": [r.status for r in reports],
            "sim_s": sim_s,
            "wall_s": wall,
        }
    finally:
        session.close()


def run(
    folder: Path,
    trials: int,
    workers: int = 1,
    tasks: list[str] | None = None,
    robots: list[str] | None = None,
    sensing: Sensing = Sensing(),  # noqa: B008 (frozen)
) -> dict[str, Any]:
    """Every case × robot × seed, perceived as `sensing` says; JSON-ready summary with
    per-trial rows."""
    cases = [c for c in load_cases(folder) if not tasks or c.task in tasks]
    jobs = [
        (str(folder), c, r, s, sensing)
        for c in cases
        for r in c.robots
        if not robots or r in robots
        for s in range(trials)
    ]
    from mars_skills.bench.sim import physics_real_time_factor

    physics_before = physics_real_time_factor()
    t0 = time.perf_counter()
    if workers > 1:
        with ProcessPoolExecutor(workers, initializer=one_render_thread) as pool:
            rows = list(pool.map(run_trial, *zip(*jobs, strict=True)))
    else:
        rows = [run_trial(*j) for j in jobs]
    summary = []
    for c in cases:
        for r in c.robots:
            mine = [
                x for x in rows if (x["task"], x["robot"], x["document"]) == (c.task, r, c.document)
            ]
            if not mine:
                continue
            sim = sum(x["sim_s"] for x in mine)
            wall = sum(x["wall_s"] for x in mine)
            summary.append(
                {
                    "task": c.task,
                    "robot": r,
                    "document": c.document,
                    "trials": len(mine),
                    "setup_failures": sum(not x["setup_ok"] for x in mine),
                    "success_rate": sum(x["success"] for x in mine) / len(mine),
                    "median_sim_s": statistics.median(x["sim_s"] for x in mine),
                    "real_time_factor": sim / wall if wall > 0 else None,
                }
            )
    return {
        "benchmark": "skills",
        "perception": perceived_with([r["perception"] for r in rows], sensing),
        "trials": trials,
        "wall_s": time.perf_counter() - t0,
        # the machine's physics-only real-time factor (calvin, ur10e) before and after: compare
        # real_time_factor figures between runs relative to it
        "physics_only_rtf": {"before": physics_before, "after": physics_real_time_factor()},
        "summary": summary,
        "rows": rows,
    }
