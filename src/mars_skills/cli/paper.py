"""`mars eval paper --out DIR`: Tables II, III and IV regenerated beside the paper's figures,
with confidence intervals, into DIR/paper.json, paper.md and paper.html."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from mars_skills.cli.common import (
    CacheOpt,
    JsonOpt,
    NoiseOpt,
    RayOpt,
    SegmenterChoice,
    SegmenterOpt,
    out,
    parse_seeds,
    print_json,
    sensing,
    user_errors,
)
from mars_skills.errors import MarsError


def parse_tables(text: str) -> tuple[int, ...]:
    """`--tables 2,3,4` as table numbers; MarsError naming the valid ones otherwise."""
    from mars_skills.eval.paper import TABLES

    try:
        tables = tuple(dict.fromkeys(int(t) for t in text.split(",") if t.strip()))
    except ValueError:
        tables = ()
    if not tables or any(t not in TABLES for t in tables):
        raise MarsError(
            f"--tables {text!r}: name tables {', '.join(map(str, TABLES))}, "
            "separated by commas (e.g. 2,3)"
        )
    return tables


@user_errors
def eval_paper(
    out_dir: Annotated[
        Path, typer.Option("--out", help="Folder for paper.json, paper.md and paper.html.")
    ],
    quick: Annotated[
        bool,
        typer.Option(
            "--quick", help="A smoke run: 1 trial per row, seed 0, 2 chains (not the paper's)."
        ),
    ] = False,
    tables: Annotated[str, typer.Option(help="Which tables: 2, 3, 4, comma-separated.")] = (
        "2,3,4"
    ),
    seeds: Annotated[
        str, typer.Option(help="Comma-separated base seeds (≥ 0); --quick uses 0.")
    ] = "0,100,200",
    task: Annotated[
        list[str] | None,
        typer.Option(help="Only these Table II/III rows (task id or row name); means over them."),
    ] = None,
    chains: Annotated[
        int | None,
        typer.Option(min=1, help="Table IV: CALVIN's first N chains (default 21; --quick 2)."),
    ] = None,
    workers: Annotated[int, typer.Option(min=1, help="Worker processes.")] = 1,
    segmenter: SegmenterOpt = SegmenterChoice.sim,
    noise: NoiseOpt = None,
    ray: RayOpt = None,
    cache: CacheOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """The paper's Tables II (with/without monitor), III (with/without memory) and IV
    (LH-MTLC chains) at the paper's trial counts, our figures (offline agents) beside the
    paper's, with Wilson intervals for rates and seeded bootstrap intervals for T_S and
    average length."""
    from mars_skills.eval import paper, table2
    from mars_skills.eval.runner import make_runner
    from mars_skills.outputs import check_writable_dir

    which = parse_tables(tables)
    seed_list = (0,) if quick else parse_seeds(seeds)
    sense = sensing(segmenter, noise)
    rows = None if not task else [r.name for r in table2.select(task)]
    check_writable_dir(out_dir, "--out")
    make_runner(workers, ray=ray, cache_dir=cache)  # checks --ray before any work
    if 4 in which:
        paper.import_lh_mtlc()  # not there yet: one line before any table runs
    result = paper.run(
        which,
        quick=quick,
        seeds=seed_list,
        workers=workers,
        sensing=sense,
        tasks=rows,
        chains=chains,
        ray=ray,
        cache_dir=cache,
        progress=True,
    )
    written = paper.write(result, out_dir)
    if as_json:
        print_json(result)
        return
    out.print(paper.to_markdown(result), markup=False, highlight=False)
    for path in written:
        out.print(f"wrote: {path}", markup=False, highlight=False)
    out.print(f"wall time: {result['wall_s']:.1f} s", markup=False, highlight=False)
