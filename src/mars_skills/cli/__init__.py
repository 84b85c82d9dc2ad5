"""The `mars` command. Each command family lives in its own module and registers here.

Every user mistake (unknown name, malformed file) ends in one red line on stderr and exit code 2;
no traceback. Commands that print data take `--json` for machines.
"""

from __future__ import annotations

import typer

from mars_skills.cli.common import bench_app
from mars_skills.cli.graph import graph
from mars_skills.cli.memory import memory_app
from mars_skills.cli.run import eval_table2, report, run
from mars_skills.cli.sim import sim_app, tasks
from mars_skills.cli.skill import skill_app

app = typer.Typer(
    no_args_is_help=True,
    add_completion=False,
    help="MARS: model-based acquisition and retrieval of manipulation skills.",
)
app.add_typer(sim_app, name="sim")
app.add_typer(skill_app, name="skill")
app.add_typer(memory_app, name="memory")
app.add_typer(bench_app, name="bench")
app.command("tasks")(tasks)
app.command("graph")(graph)
app.command("run")(run)
app.command("report")(report)
eval_app = typer.Typer(no_args_is_help=True, help="Regenerate the paper's tables.")
eval_app.command("table2")(eval_table2)
app.add_typer(eval_app, name="eval")

__all__ = ["app"]
