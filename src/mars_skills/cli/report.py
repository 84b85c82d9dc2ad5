"""`mars report RUN_DIR`: one self-contained HTML page of a run; `--rerun FILE.rrd` also writes
the trace as a Rerun recording (optional extra `mars-skills[rerun]`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from mars_skills.cli.common import out, user_errors


@user_errors
def report(
    run_dir: Annotated[Path, typer.Argument(help="A folder written by `mars run --out`.")],
    html_out: Annotated[Path | None, typer.Option("--html", help="Where to write.")] = None,
    rerun_out: Annotated[
        Path | None,
        typer.Option(
            "--rerun",
            help="Also write the trace as a Rerun recording (.rrd): images, scene-graph boxes "
            "and relations, TCP path, per trial and step. Needs mars-skills\\[rerun].",
        ),
    ] = None,
) -> None:
    """Write one self-contained HTML page of a run (trials, success over trials, telemetry
    charts, before/after images, skills, verdicts)."""
    from mars_skills.report import load_run, write_report, write_rerun
    from mars_skills.report.rerun import import_rerun

    load_run(run_dir)  # a folder without a readable trace: one line, before anything is written
    if rerun_out is not None:
        import_rerun()  # a missing SDK: the install line, before anything is written
    out.print(f"report: {write_report(run_dir, html_out)}", markup=False, highlight=False)
    if rerun_out is not None:
        path = write_rerun(run_dir, rerun_out)
        out.print(f"rerun: {path} (open with: rerun {path})", markup=False, highlight=False)
