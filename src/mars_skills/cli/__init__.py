"""The `mars` command. Each command family lives in its own module and registers here.

Every user mistake (unknown name, malformed file) ends in one red line on stderr and exit code 2;
no traceback. Commands that print data take `--json` for machines.
"""

from __future__ import annotations

import sys

import typer

from mars_skills.cli.camera import camera_app
from mars_skills.cli.common import bench_app, fail
from mars_skills.cli.graph import graph
from mars_skills.cli.lab import lab_app
from mars_skills.cli.lh_mtlc import eval_lh_mtlc
from mars_skills.cli.memory import memory_app
from mars_skills.cli.novel import eval_novel
from mars_skills.cli.paper import eval_paper
from mars_skills.cli.report import report
from mars_skills.cli.run import eval_table2, run
from mars_skills.cli.sim import sim_app, tasks
from mars_skills.cli.skill import skill_app

app = typer.Typer(
    no_args_is_help=True,
    add_completion=False,
    help="MARS: model-based acquisition and retrieval of manipulation skills.",
    pretty_exceptions_show_locals=False,  # locals can hold secrets (API keys)
)
app.add_typer(sim_app, name="sim")
app.add_typer(skill_app, name="skill")
app.add_typer(memory_app, name="memory")
app.add_typer(bench_app, name="bench")
app.add_typer(lab_app, name="lab")
app.add_typer(camera_app, name="camera")
app.command("tasks")(tasks)
app.command("graph")(graph)
app.command("run")(run)
app.command("report")(report)
eval_app = typer.Typer(no_args_is_help=True, help="Regenerate the paper's tables.")
eval_app.command("table2")(eval_table2)
eval_app.command("novel")(eval_novel)
eval_app.command("lh-mtlc")(eval_lh_mtlc)
eval_app.command("paper")(eval_paper)
app.add_typer(eval_app, name="eval")


def main(args: list[str] | None = None) -> None:
    """The console script: `app`, with click's usage errors (a bad option value, an unknown
    option) as one `error:` line naming the option and the valid range, exit status 2."""
    try:
        code = app(args=args, prog_name="mars", standalone_mode=False)
    except typer.Abort:
        fail("aborted")
        sys.exit(1)
    except typer.TyperException as e:  # click's usage errors, vendored by typer
        ctx = getattr(e, "ctx", None)
        if type(e).__name__ == "NoArgsIsHelpError":  # `mars sim`: the group's help
            e.show()  # type: ignore[attr-defined]
            sys.exit(2)
        hint = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
        fail(e.format_message() + hint)
        sys.exit(int(getattr(e, "exit_code", 2)))
    sys.exit(code if isinstance(code, int) else 0)


__all__ = ["app", "main"]
