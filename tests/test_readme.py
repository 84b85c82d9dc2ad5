"""Every `mars` command in the README's "Commands" section runs as written.

The commands run in order, in a shell (globs expand as they would for a user), from a folder
that holds the repository's `examples/` so relative paths mean what they mean in the repo.
Model commands reach loopback servers that speak each provider's protocol: the providers'
hosts are configured the way their SDKs read them (`OPENAI_BASE_URL`, `ANTHROPIC_BASE_URL`),
and the README's Ollama URL (localhost:11434) is served too. Requests to any other host are
refused. Evaluations and benchmarks (the second block) take minutes to an hour: each is run
as written with a few options appended that shrink it (the last value of an option wins), and
every option it writes is checked by the command-line parser on the way.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from providers import ProviderServer

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
OLLAMA_PORT = 11434
# appended to each long command: the same command on a small case
SMALL = {
    "eval table2": "--trials 1 --seeds 0 --variants mars --task open_drawer",
    "eval novel": "--objects tea_box --robots ur10e --tasks lift --trials 1 --memory empty",
    "bench sim": "--sim-seconds 0.2 --frames 1 --scene tabletop --robot ur10",
    "bench control": "",
    "bench graph": "--repeats 1 --scene tabletop",
    "bench graph-accuracy": "--seeds 1 --scene tabletop",
    "bench memory": "",
    "bench skills": "--trials 1 --task open_drawer --robot ur10e",
    "bench cri": "--seconds 2 --commands 20",
    "eval paper": "--quick --tables 2 --task pick_place_cube",
    "eval lh-mtlc": "--chains 1 --variants mars --max-skills 2",
}


def readme_commands() -> tuple[list[str], list[str]]:
    """(quick commands, long commands): the `mars ...` lines of the bash blocks of the
    README's Commands section, continuation lines joined, comments dropped."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text[text.index("## Commands") :]
    section = section[: section.index("\n## ", 1)]
    blocks = re.findall(r"```bash\n(.*?)```", section, re.DOTALL)
    assert len(blocks) == 2, "the Commands section has a quick block and a long block"
    out = []
    for block in blocks:
        joined = block.replace("\\\n", " ")
        cmds = []
        for line in joined.splitlines():
            line = line.split("  #")[0].strip()
            if line.startswith("mars "):
                cmds.append(line)
        out.append(cmds)
    return out[0], out[1]


QUICK, LONG = readme_commands()


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    work = tmp_path_factory.mktemp("readme")
    (work / "examples").symlink_to(ROOT / "examples")
    return work


@pytest.fixture(scope="module")
def env() -> Iterator[dict[str, str]]:
    oai, ant = ProviderServer("openai"), ProviderServer("anthropic")
    try:
        ollama = ProviderServer("openai", port=OLLAMA_PORT)
    except OSError:
        ollama = None
    e = {
        **os.environ,
        "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}",
        "OPENAI_API_KEY": "sk-readme-openai-0000000000",
        "ANTHROPIC_API_KEY": "sk-ant-readme-0000000000",
        "OPENAI_BASE_URL": oai.url,
        "ANTHROPIC_BASE_URL": ant.url,
        "MARS_ALLOW_MODEL_REQUESTS": "0",  # loopback only
        "MARS_MEMORY": "",
        "COLUMNS": "120",
    }
    e["_OLLAMA"] = "1" if ollama is not None else ""
    yield e
    for server in (oai, ant, ollama):
        if server is not None:
            server.close()


def sh(cmd: str, cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        ["bash", "-c", cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=900
    )


def test_the_readme_has_commands() -> None:
    assert len(QUICK) >= 15 and len(LONG) >= 5
    assert {c.split()[1] for c in QUICK} >= {"run", "report", "sim", "skill", "memory", "graph"}


def test_quick_commands_run_as_written(workdir: Path, env: dict[str, str]) -> None:
    for cmd in QUICK:
        if "localhost:11434" in cmd and not env["_OLLAMA"]:
            continue  # something else holds Ollama's port here; nothing to stand in for it
        r = sh(cmd, workdir, env)
        assert r.returncode == 0, f"{cmd}\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}"
        assert "Traceback" not in r.stderr, cmd
    assert (workdir / "runs" / "cup" / "report.html").is_file()
    assert (workdir / "runs" / "cup.gif").is_file()
    assert (workdir / "runs" / "mem_copy").is_dir()


@pytest.mark.parametrize("cmd", LONG, ids=[" ".join(c.split()[1:3]) for c in LONG])
def test_long_commands_run_as_written_on_a_small_case(
    workdir: Path, env: dict[str, str], cmd: str
) -> None:
    family = " ".join(cmd.split()[1:3])
    assert family in SMALL, f"add a small case for {family!r} to SMALL"
    r = sh(f"{cmd} {SMALL[family]}", workdir, env)
    assert r.returncode == 0, f"{cmd}\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}"
    assert shlex.split(cmd)[-1] != "--json" or r.stdout.lstrip().startswith("{")
