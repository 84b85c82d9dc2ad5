"""`mars eval lh-mtlc`: CALVIN's long-horizon multi-task language-control protocol."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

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
    print_json,
    sensing,
    user_errors,
)
from mars_skills.errors import MarsError


@user_errors
def eval_lh_mtlc(
    chains: Annotated[
        int, typer.Option(min=1, help="The first N of CALVIN's 1000 evaluation chains.")
    ] = 1000,
    variants: Annotated[str, typer.Option(help="mars,no_monitor")] = "mars,no_monitor",
    instructions: Annotated[
        Path | None,
        typer.Option(
            help='A JSON list of {"task": …, "instruction": …} (one or more phrasings per '
            "task; default: the project's own, one per task)."
        ),
    ] = None,
    robot: Annotated[str, typer.Option("--robot", "-r", help="ur10, ur10e or rebel.")] = "ur10e",
    workers: WorkersOpt = 1,
    max_skills: Annotated[int, typer.Option(min=1, help="Skill executions per subtask.")] = 8,
    segmenter: SegmenterOpt = SegmenterChoice.sim,
    noise: NoiseOpt = None,
    ray: RayOpt = None,
    cache: CacheOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """CALVIN's LH-MTLC protocol on our calvin desk: chains of five instructions from CALVIN's
    generator, one reset per chain, after a learning phase (offline agents: our figures, not
    CALVIN policies' or the paper's)."""
    from mars_skills.eval import lh_mtlc
    from mars_skills.eval.runner import make_runner
    from mars_skills.robots import get_robot

    names = tuple(v.strip() for v in variants.split(",") if v.strip())
    if not names:
        raise MarsError(f"--variants {variants!r} names none; valid: {', '.join(lh_mtlc.VARIANTS)}")
    bad = [v for v in names if v not in lh_mtlc.VARIANTS]
    if bad:
        raise MarsError(f"unknown variant {bad[0]!r}; valid: {', '.join(lh_mtlc.VARIANTS)}")
    get_robot(robot)  # an unknown robot: one line naming the valid ones
    sense = sensing(segmenter, noise)
    make_runner(workers, ray=ray, cache_dir=cache)  # checks --ray before any work
    try:
        phrasings = None if instructions is None else lh_mtlc.load_instructions(instructions)
    except MarsError as e:
        raise MarsError(f"--instructions {e}") from None
    result = lh_mtlc.run(
        chains,
        names,
        robot,
        phrasings,
        workers,
        sensing=sense,
        max_skills=max_skills,
        ray=ray,
        cache_dir=cache,
        progress=True,
    )
    if as_json:
        print_json(result)
        return
    learning = result["learning"]
    t = Table(
        "variant",
        *[f"{i} in a row" for i in range(1, 6)],
        "avg len",
        title=f"LH-MTLC, {chains} chains, {robot} (offline agents; {sense.label}); learning: "
        f"{learning['trials']} trials over {learning['tasks']} tasks",
    )
    for v in names:
        r = result["variants"][v]
        t.add_row(v, *[f"{100 * p:.1f}%" for p in r["success_by_position"]], f"{r['avg_len']:.2f}")
    out.print(t)
    out.print(f"wall {result['wall_s']:.0f} s", highlight=False)
