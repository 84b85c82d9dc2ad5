"""`mars eval novel`: the novel-object benchmark (objects no shipped scene has)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer
from rich.table import Table

from mars_skills.cli.common import (
    CacheOpt,
    JsonOpt,
    NoiseOpt,
    RayOpt,
    SegmenterChoice,
    SegmenterOpt,
    WorkersOpt,
    out,
    parse_seeds,
    print_json,
    sensing,
    user_errors,
)
from mars_skills.errors import MarsError, UnknownNameError


def _names(flag: str, text: str, valid: tuple[str, ...] | None = None) -> list[str]:
    """The comma-separated names of `text`; MarsError if none, UnknownNameError for one that
    is not in `valid` (when given)."""
    names = list(dict.fromkeys(n.strip() for n in text.split(",") if n.strip()))
    if not names:
        raise MarsError(
            f"{flag} {text!r} names none" + (f"; valid: {', '.join(valid)}" if valid else "")
        )
    for n in names:
        if valid is not None and n not in valid:
            raise UnknownNameError(flag.removeprefix("--").rstrip("s"), n, valid)
    return names


def _fmt(row: dict[str, Any]) -> str:
    per = row["skills_per_success"]
    return f"{100 * row['S_R']:.0f}% / {row['T_S']:.1f} / {'-' if per is None else f'{per:.1f}'}"


@user_errors
def eval_novel(
    objects: Annotated[
        str | None, typer.Option(help="Comma-separated object names (default: every scene's).")
    ] = None,
    robots: Annotated[str, typer.Option(help="Comma-separated: ur10, ur10e, rebel.")] = (
        "ur10,ur10e,rebel"
    ),
    tasks: Annotated[str, typer.Option(help="Comma-separated: into_basket, onto_pad, lift.")] = (
        "into_basket,onto_pad,lift"
    ),
    trials: Annotated[int, typer.Option(min=1, help="Trials per cell.")] = 5,
    seeds: Annotated[str, typer.Option(help="Comma-separated base seeds (≥ 0).")] = "0",
    workers: WorkersOpt = 1,
    memory: Annotated[
        str, typer.Option(help="empty | transfer (learned the cup and the concave box) | both.")
    ] = "both",
    max_skills: Annotated[int, typer.Option(min=1, help="Skill executions per trial.")] = 8,
    scenes: Annotated[Path, typer.Option(help="Folder of the novel-object scene files.")] = Path(
        "examples/scenes/novel"
    ),
    out_dir: Annotated[
        Path | None, typer.Option("--out", help="A trace folder per cell under this (new) folder.")
    ] = None,
    segmenter: SegmenterOpt = SegmenterChoice.sim,
    noise: NoiseOpt = None,
    ray: RayOpt = None,
    cache: CacheOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Novel objects: S_R, T_S and skills per success per (object, robot, task), from an empty
    memory and from one that learned the paper's cup and concave box (offline agents)."""
    from mars_skills.eval import novel
    from mars_skills.eval.runner import make_runner
    from mars_skills.outputs import check_writable_dir

    robot_list = tuple(_names("--robots", robots, novel.ROBOTS))
    task_list = tuple(_names("--tasks", tasks, tuple(novel.TASKS)))
    starts = {"both": novel.MEMORIES, "empty": ("empty",), "transfer": ("transfer",)}
    if memory not in starts:
        raise MarsError(f"--memory {memory!r}; valid: empty, transfer, both")
    seed_list = parse_seeds(seeds)
    sense = sensing(segmenter, noise)
    make_runner(workers, ray=ray, cache_dir=cache)  # checks --ray before any work
    object_list = None if objects is None else _names("--objects", objects)
    novel.pick(novel.discover(scenes), object_list)  # every name checked before any work
    if out_dir is not None:
        check_writable_dir(out_dir, "--out")
        if out_dir.is_dir() and any(out_dir.iterdir()):
            raise MarsError(f"--out {out_dir} is not empty; choose a new folder")
    result = novel.run(
        object_list,
        robot_list,
        task_list,
        trials,
        seed_list,
        workers,
        starts[memory],
        max_skills,
        scenes,
        out_dir,
        sense,
        ray,
        cache,
        progress=True,  # on stderr, and only when it is a terminal
    )
    if as_json:
        print_json(result)
        return
    mems = list(starts[memory])
    t = Table(
        "object",
        "robot",
        "task",
        *[f"{m}: S_R / T_S / skills per success" for m in mems],
        title=f"Novel objects, {trials} trials × seeds {list(seed_list)} "
        f"(offline agents; {sense.label})",
    )
    rows: dict[tuple[str, str, str], dict[str, Any]] = {}
    for r in result["table"]:
        rows.setdefault((r["object"], r["robot"], r["task"]), {})[r["memory"]] = r
    for (o, rb, k), by_mem in rows.items():
        t.add_row(o, rb, k, *[_fmt(by_mem[m]) for m in mems])
    t.add_row("Mean", "", "", *[_fmt(result["mean"][m]) for m in mems])
    out.print(t)
