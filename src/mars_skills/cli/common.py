"""Shared pieces of the `mars` command: consoles, common options, the user-error guard."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from enum import StrEnum
from functools import wraps
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, TypeVar

import typer
from rich.console import Console
from rich.markup import escape

from mars_skills.errors import MarsError

if TYPE_CHECKING:
    from mars_skills.sensing import Sensing

out = Console()
err = Console(stderr=True)
F = TypeVar("F", bound=Callable[..., Any])

bench_app = typer.Typer(no_args_is_help=True, help="Benchmarks (print JSON with --json).")

SceneOpt = Annotated[str, typer.Option("--scene", "-s", help="Scene name or path to a .toml file.")]
RobotOpt = Annotated[
    str | None, typer.Option("--robot", "-r", help="ur10, ur10e or rebel (default: the scene's).")
]
SeedOpt = Annotated[
    int,
    typer.Option(min=0, help="Random seed, ≥ 0 (scene randomization and everything else)."),
]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print JSON instead of tables.")]


class SegmenterChoice(StrEnum):
    sim = "sim"
    geometric = "geometric"


SegmenterOpt = Annotated[
    SegmenterChoice,
    typer.Option(
        help="sim: the renderer's object ids (no real camera has them); geometric: no ids, "
        "planes + clusters matched to the scene file's objects."
    ),
]
NoiseOpt = Annotated[
    str | None,
    typer.Option(
        help="Sensor noise preset: none (a perfect camera) or realsense (sim/noise.py); "
        "default: the scene file's [sensors], else none."
    ),
]
WorkersOpt = Annotated[
    int,
    typer.Option(min=1, help="Cells run at once: worker processes (Ray tasks with --ray)."),
]
RayOpt = Annotated[
    str | None,
    typer.Option(
        "--ray",
        metavar="auto|ADDRESS",
        help="Run the cells on Ray: auto (the cluster RAY_ADDRESS names, else a local Ray with "
        "--workers CPUs) or a cluster's HOST:PORT / ray://HOST:PORT. "
        "Needs the extra mars-skills\\[ray].",
    ),
]
CacheOpt = Annotated[
    Path | None,
    typer.Option(
        "--cache",
        metavar="DIR",
        help="Keep each finished cell as a JSON file in DIR; a rerun takes the cells found "
        "there (same arguments, same code) instead of running them: resumes a stopped run.",
    ),
]


def fail(message: str) -> None:
    """Print one red `error:` line on stderr (the message is shown literally, never as markup)."""
    err.print(f"[bold red]error:[/] {escape(message)}", highlight=False, soft_wrap=True)


def user_errors(fn: F) -> F:
    """Turn MarsError (and an OSError on a user's path) into one clear line on stderr and exit
    status 2, no traceback."""

    @wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except MarsError as e:
            fail(str(e))
            raise typer.Exit(2) from None
        except OSError as e:  # a path the user named: unwritable, a file where a folder goes
            where = f"{e.filename}: " if e.filename else ""
            fail(f"{where}{e.strerror or e}")
            raise typer.Exit(2) from None

    return wrapper  # type: ignore[return-value]


def parse_seeds(text: str) -> tuple[int, ...]:
    """`--seeds 0,100,200` as integers; MarsError (one line) for anything else or a seed < 0."""
    try:
        seeds = tuple(int(s) for s in text.split(","))
    except ValueError:
        raise MarsError(
            f"--seeds {text!r}: write non-negative integers separated by commas, e.g. 0,100,200"
        ) from None
    if any(s < 0 for s in seeds):
        raise MarsError(f"--seeds {text!r}: seeds must be ≥ 0")
    return seeds


def check_instruction(instruction: str) -> str:
    """The instruction without surrounding blanks; MarsError if nothing is left."""
    text = instruction.strip()
    if not text:
        raise MarsError(
            'the instruction is empty; say what the robot should do, e.g. "open the drawer"'
        )
    return text


def print_json(data: Any) -> None:
    sys.stdout.write(json.dumps(data, indent=2) + "\n")


def sensing(segmenter: SegmenterChoice | str, noise: str | None) -> Sensing:
    """The `Sensing` record of --segmenter/--noise; one-line MarsError for an unknown name."""
    from mars_skills.sensing import Sensing

    return Sensing(segmenter=str(segmenter), noise=noise)  # type: ignore[arg-type]  # checked
