"""CALVIN's long-horizon multi-task language control (LH-MTLC) protocol on our calvin desk.

Chains come from CALVIN's generator (`calvin_chains.py`): 1000 chains of five subtasks, each
from one of 192 symbolic start states made physical on our desk (calvin.md §2.4). One reset
per chain and none between subtasks: every subtask is one trial of the MARS loop with
`LoopConfig(reset=False, trials=1)`, scored by its task oracle (simulator ground truth, after
the loop's 0.5 s settle); a chain ends at its first failure (§2.1). A monitor's reset request
ends the subtask (the run allows none), and the oracle scores what is there.

Skills are learned first, as the paper pre-learned them: every task once, from a start state
that CALVIN's rules reach with the shortest valid prefix of tasks (`learning_prefixes`), with
the MARS loop and one memory folder. Every chain then starts from a fresh copy of that memory,
so chains are independent of order and of how they are spread over workers.

Metrics (§2.5): per chain the number of consecutive successes (0–5); success by position
i = share of chains with at least i; avg len = their sum; successes/attempts per task.
Figures are ours, from rule-based agents in MuJoCo — not CALVIN policies' or the paper's.
"""

from __future__ import annotations

import collections
import json
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mars_skills.errors import MarsError, UnknownNameError
from mars_skills.eval import calvin_chains
from mars_skills.eval.calvin_chains import (
    BLOCKS,
    CATEGORIES,
    CHAIN_LENGTH,
    Chain,
    StartScene,
    State,
    fnv1_32,
    initial_states,
    next_states,
    start_scene,
)
from mars_skills.sensing import Sensing, perceived_with

VARIANTS = ("mars", "no_monitor")
SCENE = "calvin"
MAX_SKILLS = 8

# The project's own phrasing per task (CALVIN-like; CALVIN's held-out sentences are not ours).
INSTRUCTIONS: dict[str, str] = {
    **{
        f"rotate_{c}_block_{d}": f"rotate the {c} block to the {d}"
        for c in ("red", "blue", "pink")
        for d in ("right", "left")
    },
    **{
        f"push_{c}_block_{d}": f"push the {c} block to the {d}"
        for c in ("red", "blue", "pink")
        for d in ("right", "left")
    },
    "move_slider_left": "slide the door to the left",
    "move_slider_right": "slide the door to the right",
    "open_drawer": "open the drawer",
    "close_drawer": "close the drawer",
    **{
        f"lift_{c}_block_table": f"lift the {c} block from the table"
        for c in ("red", "blue", "pink")
    },
    **{
        f"lift_{c}_block_slider": f"lift the {c} block from the sliding cabinet"
        for c in ("red", "blue", "pink")
    },
    **{
        f"lift_{c}_block_drawer": f"lift the {c} block from the drawer"
        for c in ("red", "blue", "pink")
    },
    "place_in_slider": "store the grasped block in the sliding cabinet",
    "place_in_drawer": "store the grasped block in the drawer",
    "stack_block": "stack the blocks",
    "unstack_block": "take the top block off the stack",
    "turn_on_lightbulb": "turn on the light bulb",
    "turn_off_lightbulb": "turn off the light bulb",
    "turn_on_led": "turn on the led",
    "turn_off_led": "turn off the led",
    "push_into_drawer": "push the block into the drawer",
}

Phrasings = Mapping[str, tuple[str, ...]]


def default_phrasings() -> dict[str, tuple[str, ...]]:
    return {task: (text,) for task, text in INSTRUCTIONS.items()}


def load_instructions(path: Path) -> dict[str, tuple[str, ...]]:
    """Phrasings from a JSON list of `{"task": …, "instruction": …}` (one or more per task);
    tasks the file does not name keep the project's phrasing. MarsError in one line naming the
    entry and the field for a bad file."""
    try:
        entries = json.loads(path.read_text(encoding="utf-8"))
    except OSError as e:
        raise MarsError(f"cannot read the instructions file {path}: {e.strerror or e}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise MarsError(f"{path} is not JSON: {e}") from None
    if not isinstance(entries, list) or not entries:
        raise MarsError(f'{path}: expected a non-empty list of {{"task": …, "instruction": …}}')
    found: dict[str, list[str]] = collections.defaultdict(list)
    for i, entry in enumerate(entries):
        if not isinstance(entry, dict):
            raise MarsError(f'{path}: entry {i} is not an object {{"task": …, "instruction": …}}')
        task = entry.get("task")
        if not isinstance(task, str) or task not in INSTRUCTIONS:
            valid = ", ".join(sorted(INSTRUCTIONS))
            raise MarsError(f"{path}: entry {i} field 'task': {task!r} is not one of: {valid}")
        text = entry.get("instruction")
        if not isinstance(text, str) or not text.strip():
            raise MarsError(
                f"{path}: entry {i} field 'instruction': expected a non-empty string, got {text!r}"
            )
        unknown = sorted(set(entry) - {"task", "instruction"})
        if unknown:
            raise MarsError(
                f"{path}: entry {i} has unknown field {unknown[0]!r} (fields: task, instruction)"
            )
        found[task].append(text.strip())
    return {**default_phrasings(), **{t: tuple(v) for t, v in found.items()}}


def instruction_for(task: str, chain: int, phrasings: Phrasings) -> str:
    """The phrasing of `task` in chain number `chain`: one of the task's phrasings, chosen by a
    hash of (chain, task), so the same chain always reads the same and chains vary."""
    options = phrasings[task]
    return options[fnv1_32(f"{chain}:{task}") % len(options)]


# ---------------------------------------------------------------------------------------------
# CALVIN's start places on our desk. The desk keeps CALVIN's scene-D frame (calvin.toml's
# header), so the two table slots are CALVIN's (calvin.md §2.4). In the cabinet the blocks
# stand 1.3 cm further back than CALVIN's y 0.092: a big block turned 67.5° would touch our
# slanted door there (calvin.toml, pink_block). z: the block's centre 0.5 mm above the board.
DESK_PLACES_M: dict[str, tuple[float, float]] = {
    "table_0": (0.05, -0.12),
    "table_1": (0.23, -0.12),
    "slider_left": (-0.2409, 0.105),
    "slider_right": (0.0703, 0.105),
}
SUPPORT_TOP_M = 0.44  # desk top and cabinet shelf, the same height in calvin.toml
SETTLE_S = 0.1


def set_start_scene(world: Any, scene: StartScene) -> None:
    """Put `world` (a calvin `World`, just reset) into the physical start `scene`: door,
    drawer, lights (the bulb's switch with it), blocks at their places and yaws; then let it
    settle for 0.1 s. The button stays released (joint 0), as CALVIN's reset leaves it."""
    from mars_skills.sim.builder import quat_from_euler_deg

    boxes = world.snapshot().objects
    world.set_articulation("slider", scene.slider_m)
    world.set_articulation("drawer", scene.drawer_m)
    world.set_articulation("button", 0.0)
    world.set_indicator("lightbulb", scene.lightbulb)
    world.set_indicator("led", scene.led)
    for block in BLOCKS:
        # the reset leaves every block upright: its box's height is the block's
        half_height = float(boxes[block].aabb_max_m[2] - boxes[block].aabb_min_m[2]) / 2
        x, y = DESK_PLACES_M[scene.places[block]]
        quat = quat_from_euler_deg((0.0, 0.0, float(np.degrees(scene.yaw_rad[block]))))
        world.set_object_pose(block, np.array([x, y, SUPPORT_TOP_M + half_height + 5e-4]), quat)
    world.step(round(SETTLE_S / world.timestep_s))
    world.forward()


# ---------------------------------------------------------------------------------------------
# The learning phase: every task once, after the shortest prefix CALVIN's rules allow.


def _prefix_to(task: str, state: State, depth: int) -> tuple[str, ...] | None:
    """The shortest valid chain (at most `depth` tasks before `task`, all of distinct
    categories, each matching exactly one branch) from `state` that ends with `task`."""
    frontier: list[tuple[tuple[str, ...], State]] = [((), state)]
    for _ in range(depth + 1):
        nxt: list[tuple[tuple[str, ...], State]] = []
        for prefix, s in frontier:
            used = {CATEGORIES[t] for t in prefix}
            if CATEGORIES[task] not in used:
                after = next_states(s, task)
                if len(after) == 1:
                    return (*prefix, task)
            for t in CATEGORIES:
                if CATEGORIES[t] in used or t == task:
                    continue
                after = next_states(s, t)
                if len(after) == 1:
                    nxt.append(((*prefix, t), after[0]))
        frontier = nxt
    return None


def learning_prefixes() -> list[tuple[int, tuple[str, ...]]]:
    """Per task, in the generator's order: (start state index, the tasks to run, ending with
    it): the shortest prefix over all start states, the first found visiting them from a
    different index per task (37·k mod 192), so the tasks learn from varied scenes."""
    states = initial_states()
    out = []
    for k, task in enumerate(CATEGORIES):
        order = [(37 * k + offset) % len(states) for offset in range(len(states))]
        found = next(
            (
                (index, prefix)
                for depth in range(CHAIN_LENGTH)
                for index in order
                if (prefix := _prefix_to(task, states[index], depth)) is not None
            ),
            None,
        )
        if found is not None:
            out.append(found)
    return out


def _agents(variant: str, seed: int) -> tuple[Any, Any]:
    from mars_skills.agents.offline import OfflineMonitor, OfflinePlanner

    if variant not in VARIANTS:
        raise UnknownNameError("LH-MTLC variant", variant, VARIANTS)
    return OfflinePlanner(), OfflineMonitor(seed=seed) if variant == "mars" else None


def _run_sequence(
    session: Any,
    tasks: Mapping[str, Any],
    sequence: Sequence[str],
    texts: Sequence[str],
    variant: str,
    seed: int,
    memory: Any,
    max_skills: int,
) -> list[dict[str, Any]]:
    """Run the subtasks in order from the scene as it is, until one fails: per subtask
    attempted, {task, instruction, success, skills, stop}."""
    from mars_skills.loop import LoopConfig, run_loop

    planner, monitor = _agents(variant, seed)
    out = []
    for name, text in zip(sequence, texts, strict=True):
        result = run_loop(
            session,
            text,
            planner,
            monitor,
            # the offline agents read the scene graph only: no pictures to render
            LoopConfig(trials=1, max_skills=max_skills, seed=seed, reset=False, images=False),
            task=tasks[name],
            memory=memory,
        )
        trial = result.trials[0]
        ok = bool(trial.success)
        out.append(
            {
                "task": name,
                "instruction": text,
                "success": ok,
                "skills": trial.skills_executed,
                "stop": trial.stop_reason,
            }
        )
        if not ok:
            break
    return out


def _session(robot: str, sensing: Sensing) -> tuple[Any, dict[str, Any]]:
    from mars_skills.backends.sim import SimSession
    from mars_skills.control.executor import ExecutorConfig
    from mars_skills.sim.tasks import tasks_for

    # thousands of subtasks per process: compiling the MPC once pays for itself many times
    executor = ExecutorConfig(mpc_jit=True)
    session = SimSession(SCENE, robot=robot, executor=executor, **sensing.session_kwargs())
    return session, {t.name: t for t in tasks_for(session.scene, robot)}


def _reset_to(session: Any, state: State, seed: int) -> None:
    session.reset(seed)
    set_start_scene(session.world, start_scene(state))


def learn(
    robot: str,
    memory_dir: Path,
    sensing: Sensing = Sensing(),  # noqa: B008 (frozen)
    max_skills: int = MAX_SKILLS,
    tasks: Sequence[str] | None = None,
) -> dict[str, Any]:
    """The learning phase into `memory_dir` (MARS loop, offline agents): every task of `tasks`
    (default all 34) once, after its shortest valid prefix (`learning_prefixes`), each
    prefix from its physical start scene. Returns {trials, tasks, memory_records, wall_s,
    learned: {task: success}}; `trials` counts every subtask run (prefixes included)."""
    from mars_skills.memory import SkillMemory

    t0 = time.perf_counter()
    states = initial_states()
    memory = SkillMemory(memory_dir)
    session, by_name = _session(robot, sensing)
    trials = 0
    learned: dict[str, bool] = {}
    try:
        for index, prefix in learning_prefixes():
            if tasks is not None and prefix[-1] not in tasks:
                continue
            _reset_to(session, states[index], seed=10_000 + index)
            texts = [INSTRUCTIONS[t] for t in prefix]
            done = _run_sequence(
                session, by_name, prefix, texts, "mars", 10_000 + index, memory, max_skills
            )
            trials += len(done)
            learned[prefix[-1]] = len(done) == len(prefix) and done[-1]["success"]
    finally:
        session.close()
    return {
        "trials": trials,
        "tasks": len(learned),
        "memory_records": len(memory.list().records),
        "wall_s": round(time.perf_counter() - t0, 3),
        "learned": learned,
    }


Documents = Mapping[str, str]
"""A skill memory's documents: file name -> JSON text (what `SkillMemory` keeps on disk)."""


def learn_cell(
    robot: str,
    sensing: Sensing = Sensing(),  # noqa: B008 (frozen)
    max_skills: int = MAX_SKILLS,
    tasks: Sequence[str] | None = None,
) -> dict[str, Any]:
    """The learning phase as a cell: {learning: `learn`'s dict, memory: its documents}. The
    chain cells carry the documents themselves, so their cache keys are the memory's content,
    the same in every run (a temporary folder's path would change every key)."""
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "learned"
        learning = learn(robot, folder, sensing, max_skills, tasks)
        documents = {f.name: f.read_text(encoding="utf-8") for f in sorted(folder.glob("*.json"))}
    return {"learning": learning, "memory": documents}


# ---------------------------------------------------------------------------------------------
# Evaluation cells


def run_chains(
    variant: str,
    numbered: Sequence[tuple[int, Chain]],
    robot: str,
    memory: Documents | None,
    phrasings: Phrasings,
    sensing: Sensing = Sensing(),  # noqa: B008 (frozen)
    max_skills: int = MAX_SKILLS,
) -> dict[str, Any]:
    """One cell: the chains `numbered` ((index among CALVIN's chains, chain) pairs) for one
    variant, each from its start scene and a fresh memory of the documents `memory` (None: no
    memory); the index picks the phrasings and seeds the monitor. Returns {variant, chains:
    [{index, state_index, result, subtasks}], perception, wall_s}."""
    from mars_skills.memory import SkillMemory

    t0 = time.perf_counter()
    session, by_name = _session(robot, sensing)
    out = []
    try:
        for i, chain in numbered:
            _reset_to(session, dict(chain.state), seed=i)
            texts = [instruction_for(t, i, phrasings) for t in chain.tasks]
            with tempfile.TemporaryDirectory() as tmp:
                store = None
                if memory is not None:
                    for name, text in memory.items():
                        (Path(tmp) / name).write_text(text, encoding="utf-8")
                    store = SkillMemory(Path(tmp))
                done = _run_sequence(
                    session, by_name, chain.tasks, texts, variant, i, store, max_skills
                )
            out.append(
                {
                    "index": i,
                    "state_index": chain.state_index,
                    "result": sum(1 for d in done if d["success"]),
                    "subtasks": done,
                }
            )
        perception = session.sensing.as_dict()
    finally:
        session.close()
    return {
        "variant": variant,
        "chains": out,
        "perception": perception,
        "wall_s": round(time.perf_counter() - t0, 3),
    }


def summarize(cells: Sequence[Mapping[str, Any]], n_chains: int) -> dict[str, Any]:
    """avg len, success by position, per-task successes/attempts and per-chain results of one
    variant's cells, chains in index order; `failures` counts the failed subtasks per task
    and stop reason."""
    done = sorted((c for cell in cells for c in cell["chains"]), key=lambda c: c["index"])
    results = [int(c["result"]) for c in done]
    by_position = [
        sum(r >= i for r in results) / n_chains if n_chains else 0.0
        for i in range(1, CHAIN_LENGTH + 1)
    ]
    per_task: dict[str, dict[str, int]] = {t: {"successes": 0, "attempts": 0} for t in CATEGORIES}
    failures: collections.Counter[tuple[str, str]] = collections.Counter()
    for c in done:
        for s in c["subtasks"]:
            per_task[s["task"]]["attempts"] += 1
            per_task[s["task"]]["successes"] += int(s["success"])
            if not s["success"]:
                failures[(s["task"], s["stop"])] += 1
    return {
        "avg_len": round(sum(by_position), 4),
        "success_by_position": [round(p, 4) for p in by_position],
        "per_task": per_task,
        "results": results,
        "failures": [
            {"task": t, "stop": why, "count": n} for (t, why), n in failures.most_common()
        ],
        "wall_s": round(sum(cell["wall_s"] for cell in cells), 3),
    }


def run(
    chains: int = 1000,
    variants: Sequence[str] = VARIANTS,
    robot: str = "ur10e",
    instructions: Phrasings | None = None,
    workers: int = 1,
    seed: int = 0,
    sensing: Sensing = Sensing(),  # noqa: B008 (frozen)
    max_skills: int = MAX_SKILLS,
    learn_tasks: Sequence[str] | None = None,
    batch: int = 10,
    ray: str | None = None,
    cache_dir: Path | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """The first `chains` of CALVIN's 1000 chains (any other count gives the generator's own
    set for that count when above 1000) per variant, after one learning phase (`learn`;
    `learn_tasks` limits it, e.g. for a quick run). Cells of `batch` chains run on
    `make_runner(workers, ...)`. `seed` is CALVIN's: the chains do not depend on it; it is
    recorded and offsets nothing else. Returns the documented dict (module docstring)."""
    from mars_skills.eval.runner import make_runner

    for v in variants:
        if v not in VARIANTS:
            raise UnknownNameError("LH-MTLC variant", v, VARIANTS)
    if chains < 1:
        raise MarsError(f"--chains must be at least 1, got {chains}")
    count = max(chains, 1000)
    phrasings = dict(instructions) if instructions is not None else default_phrasings()
    t0 = time.perf_counter()
    runner = make_runner(workers, ray=ray, cache_dir=cache_dir, progress=progress)
    learn_tasks = tuple(learn_tasks) if learn_tasks is not None else None
    (learned,) = runner.map(
        learn_cell, [(robot, sensing, max_skills, learn_tasks)], label="lh-mtlc learning"
    )
    learning, memory = learned["learning"], learned["memory"]
    numbered = list(enumerate(calvin_chains.chains(count)[:chains]))
    batches = [numbered[i : i + batch] for i in range(0, len(numbered), batch)]
    jobs = [
        (v, b, robot, memory, phrasings, sensing, max_skills) for v in variants for b in batches
    ]
    cells = runner.map(run_chains, jobs, label="lh-mtlc")
    return {
        "benchmark": "lh_mtlc",
        "agents": "offline (rule-based, not a language model)",
        "perception": perceived_with([c["perception"] for c in cells], sensing),
        "chains": chains,
        "robot": robot,
        "seed": seed,
        "instructions": "file" if instructions is not None else "project",
        "learning": learning,
        "variants": {
            v: summarize([c for c in cells if c["variant"] == v], chains) for v in variants
        },
        "wall_s": round(time.perf_counter() - t0, 3),
    }
