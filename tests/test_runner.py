"""The evaluation runner: the same results on every engine, a cell cache that resumes, errors
that name their cell, and the CLI flags that choose them."""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any

import pytest
from rich.console import Console

from mars_skills.errors import MarsError
from mars_skills.eval import table2
from mars_skills.eval.cache import CellCache, canonical, code_version
from mars_skills.eval.progress import CellProgress
from mars_skills.eval.runner import RAY_EXTRA, make_runner
from mars_skills.sensing import Sensing

# two cheap real cells: one trial of at most one skill each, on two rows and seeds
REAL_JOBS = [
    (table2.TABLE_II[0], "planner_only", 0, 1, 1, Sensing()),
    (table2.TABLE_II[3], "mars", 100, 1, 1, Sensing()),
]


def without_wall(cells: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in c.items() if k != "wall_s"} for c in cells]


@pytest.fixture(scope="module")
def serial_cells() -> list[dict[str, Any]]:
    return without_wall(make_runner(1).map(table2.run_one, REAL_JOBS))


def counted(log: str, x: int, fail_on: int | None = None) -> dict[str, Any]:
    """A cell that appends a line to `log` per call (processes share no memory)."""
    with open(log, "a", encoding="utf-8") as f:
        f.write(f"{x}\n")
    if x == fail_on:
        raise ValueError(f"cell {x} fails")
    return {"x": x, "square": x * x, "pair": (x, -x)}


def calls(log: Path) -> list[int]:
    return sorted(int(s) for s in log.read_text().split()) if log.exists() else []


def test_pool_gives_the_serial_results_in_job_order(serial_cells: list[dict[str, Any]]) -> None:
    assert [c["task"] for c in serial_cells] == ["Open Drawer", "Press Button"]
    pooled = make_runner(2).map(table2.run_one, REAL_JOBS, label="pool")
    assert without_wall(pooled) == serial_cells


def test_ray_gives_the_serial_results(serial_cells: list[dict[str, Any]]) -> None:
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'mars-skills[ray]')")
    try:
        cells = make_runner(2, ray="auto").map(table2.run_one, REAL_JOBS, label="ray")
    finally:
        ray.shutdown()
    assert without_wall(cells) == serial_cells


def test_an_unreachable_ray_cluster_is_one_clear_error() -> None:
    pytest.importorskip("ray", reason="Ray is not installed (pip install 'mars-skills[ray]')")
    with pytest.raises(MarsError, match=r"no Ray cluster answers at 127\.0\.0\.1:1"):
        make_runner(2, ray="127.0.0.1:1").map(counted, [("unused", 0)])


def test_the_cache_resumes_running_only_the_missing_cells(tmp_path: Path) -> None:
    log, cache = tmp_path / "calls.log", tmp_path / "cache"
    jobs = [(str(log), x) for x in range(4)]
    first = make_runner(2, cache_dir=cache).map(counted, jobs)
    assert calls(log) == [0, 1, 2, 3]
    files = sorted(cache.glob("*.json"))
    assert len(files) == 4 and not list(cache.glob(".*.tmp"))
    assert first[1] == {"x": 1, "square": 1, "pair": [1, -1]}  # as read back from JSON
    key = CellCache(cache).key(counted, jobs[2])
    CellCache(cache).path(key).unlink()  # as if the run was stopped before cell 2 finished
    CellCache(cache).path(CellCache(cache).key(counted, jobs[0])).write_text("{trunc")
    again = make_runner(1, cache_dir=cache).map(counted, jobs)
    assert calls(log) == [0, 0, 1, 2, 2, 3]  # the deleted and the unreadable cell, only
    assert again == first


def test_a_failing_cell_is_not_cached_and_is_named(tmp_path: Path) -> None:
    log, cache = tmp_path / "calls.log", tmp_path / "cache"
    jobs = [(str(log), x, 2) for x in range(3)]
    with pytest.raises(ValueError, match="cell 2 fails") as info:
        make_runner(1, cache_dir=cache).map(counted, jobs)
    assert any("counted(" in n and ", 2, 2)" in n for n in info.value.__notes__)
    assert len(list(cache.glob("*.json"))) == 2  # the cells before it are kept
    with pytest.raises(ValueError) as info:
        make_runner(2, cache_dir=cache).map(counted, jobs)
    assert any("test_runner:counted" in n for n in info.value.__notes__)
    assert calls(log) == [0, 1, 2, 2]


def test_cache_keys_are_canonical_and_follow_every_input(tmp_path: Path) -> None:
    scene = tmp_path / "scene.toml"
    scene.write_text("a = 1\n")
    row = table2.TABLE_II[0]
    assert canonical((row, Sensing(), scene, {"b": (1, 2)})) == canonical(
        [row, Sensing(), Path(str(scene)), {"b": [1, 2]}]
    )
    cache = CellCache(tmp_path)
    base = cache.key(table2.run_one, (row, "mars", 0, 1, 1, scene))
    assert base == cache.key(table2.run_one, (row, "mars", 0, 1, 1, scene))
    assert base != cache.key(table2.run_one, (row, "mars", 1, 1, 1, scene))
    assert base != cache.key(counted, (row, "mars", 0, 1, 1, scene))
    scene.write_text("a = 2\n")  # an edited input file is a new cell
    assert base != cache.key(table2.run_one, (row, "mars", 0, 1, 1, scene))
    assert code_version().startswith("0.")
    with pytest.raises(TypeError, match=r"cannot hold a builtins\.object"):
        canonical((object(),))


def test_a_result_that_is_not_json_leaves_no_file(tmp_path: Path) -> None:
    cache = CellCache(tmp_path)
    with pytest.raises(TypeError, match="not JSON-able"):
        cache.store("k", counted, (1,), {"x": object()})
    assert list(tmp_path.iterdir()) == []


def test_bad_ray_input_is_one_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(MarsError, match="--ray 'local host': write auto"):
        make_runner(2, ray="local host")
    with pytest.raises(MarsError, match="--workers 0"):
        make_runner(0)
    import importlib.util

    find_spec = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "ray" else find_spec(name, *a)
    )
    with pytest.raises(MarsError) as info:
        make_runner(2, ray="auto")
    assert str(info.value) == RAY_EXTRA


def test_the_progress_bar_shows_label_counts_and_eta() -> None:
    text = io.StringIO()
    console = Console(file=text, force_terminal=True, width=120)
    with CellProgress("table2", 3, 1, True, console) as bar:
        bar.advance()
    shown = text.getvalue()
    assert "table2" in shown and "2/3" in shown and "1 cached" in shown and "ETA" in shown
    quiet = io.StringIO()
    with CellProgress("table2", 3, 1, True, Console(file=quiet, force_terminal=False)) as bar:
        bar.advance()
    assert quiet.getvalue() == ""


def mars(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    from mars_skills.cli import main

    with pytest.raises(SystemExit) as exc:
        main(list(args))
    captured = capsys.readouterr()
    return (exc.value.code if isinstance(exc.value.code, int) else 1), captured.out, captured.err


@pytest.mark.parametrize("command", ["table2", "novel"])
def test_cli_bad_ray_is_one_line_exit_2(capsys: pytest.CaptureFixture[str], command: str) -> None:
    code, _, err = mars(capsys, "eval", command, "--ray", "not an address", "--workers", "2")
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1 and "--ray" in lines[0], err


def test_cli_cache_resumes_table2(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    args = ["eval", "table2", "--trials", "1", "--seeds", "0", "--variants", "planner_only"]
    args += ["--task", "open_drawer", "--max-skills", "1", "--cache", str(tmp_path), "--json"]
    code, first, _ = mars(capsys, *args)
    assert code == 0
    (cell,) = tmp_path.glob("*.json")
    stamp = cell.stat().st_mtime_ns
    code, second, _ = mars(capsys, *args)
    assert code == 0 and cell.stat().st_mtime_ns == stamp  # taken from the cache, not rerun
    a, b = json.loads(first), json.loads(second)
    assert a["cells"] == b["cells"] and a["table"] == b["table"]


_KILLED_PARENT = """
import multiprocessing, sys, threading, time
from mars_skills.eval.runner import PoolEngine

if __name__ == "__main__":
    cells = PoolEngine(2).run(time.sleep, [(120,), (120,)])
    threading.Thread(target=lambda: list(cells), daemon=True).start()
    while len(multiprocessing.active_children()) < 2:
        time.sleep(0.05)
    time.sleep(1.0)  # the workers' initializers have run
    pids = [p.pid for p in multiprocessing.active_children() if p.name.startswith("Spawn")]
    print(" ".join(map(str, pids)), flush=True)
    time.sleep(120)
"""


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")  # a zombie has exited; nobody may reap it in a container


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads process states from /proc")
def test_pool_workers_exit_when_their_parent_is_killed(tmp_path: Path) -> None:
    """A parent killed with SIGKILL cannot shut its pool down: its workers notice within a
    few seconds and exit, instead of computing cells nobody collects."""
    import signal
    import subprocess
    import sys
    import time

    script = tmp_path / "parent.py"
    script.write_text(_KILLED_PARENT)
    with subprocess.Popen(
        [sys.executable, str(script)], stdout=subprocess.PIPE, text=True
    ) as parent:
        try:
            assert parent.stdout is not None
            pids = [int(p) for p in parent.stdout.readline().split()]
            assert len(pids) == 2 and all(_alive(p) for p in pids)
            parent.send_signal(signal.SIGKILL)
            parent.wait(10)
            deadline = time.monotonic() + 10
            while any(_alive(p) for p in pids) and time.monotonic() < deadline:
                time.sleep(0.1)
            assert not any(_alive(p) for p in pids), pids
        finally:
            parent.kill()
