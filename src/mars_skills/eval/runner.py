"""The evaluation runner: one seam that maps a cell function over jobs — in this process, on a
local process pool, or on Ray — with the same results, in job order, whichever engine runs them.

With a `cache_dir`, every finished cell is kept as a JSON file (see `mars_skills.eval.cache`) as
soon as it finishes, and cells already there are not run again: an interrupted evaluation
resumes where it stopped.
"""

from __future__ import annotations

import contextlib
import importlib.util
import logging
import multiprocessing
import os
import re
import socket
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, TypeVar

from mars_skills.errors import MarsError
from mars_skills.eval.cache import CellCache, function_name
from mars_skills.eval.progress import CellProgress
from mars_skills.sim.framebuffer import one_render_thread

T = TypeVar("T")
RAY_EXTRA = "--ray needs the optional extra: pip install 'mars-skills[ray]'"
_ADDRESS = re.compile(r"(ray://)?[A-Za-z0-9_.\-\[\]:]+:\d{1,5}")


class Runner(Protocol):
    """Runs `fn(*job)` for every job; results in job order."""

    @property
    def workers(self) -> int:
        """Cells run at once."""
        ...

    def map(
        self, fn: Callable[..., T], jobs: Sequence[tuple[Any, ...]], *, label: str = ""
    ) -> list[T]:
        """`[fn(*job) for job in jobs]`, possibly in parallel. `fn` is a top-level function,
        the jobs' arguments picklable (JSON-able for a cache). A cell that raises stops the
        map; its exception propagates with a note naming the cell's arguments."""
        ...


class Engine(Protocol):
    """Where cells run: yields (job index, result) as each cell finishes, in any order."""

    @property
    def workers(self) -> int: ...

    def run(
        self, fn: Callable[..., Any], jobs: Sequence[tuple[Any, ...]]
    ) -> Iterator[tuple[int, Any]]: ...


def name_cell(error: BaseException, fn: Callable[..., Any], job: tuple[Any, ...]) -> None:
    """Add a note to `error` naming the cell that raised it."""
    error.add_note(f"in the cell {function_name(fn)}{_short(job)}")


def _short(job: tuple[Any, ...], limit: int = 400) -> str:
    text = repr(job)
    return text if len(text) <= limit else text[: limit - 3] + "..."


@dataclass(frozen=True)
class SerialEngine:
    """Every cell in this process, one after the other."""

    workers: int = 1

    def run(
        self, fn: Callable[..., Any], jobs: Sequence[tuple[Any, ...]]
    ) -> Iterator[tuple[int, Any]]:
        for i, job in enumerate(jobs):
            try:
                result = fn(*job)
            except Exception as e:
                name_cell(e, fn, job)
                raise
            yield i, result


@dataclass(frozen=True)
class PoolEngine:
    """Cells on a local pool of `workers` (spawned) processes, one render thread each."""

    workers: int

    def run(
        self, fn: Callable[..., Any], jobs: Sequence[tuple[Any, ...]]
    ) -> Iterator[tuple[int, Any]]:
        if not jobs:
            return
        # spawned, not forked: a fork of a process that has rendered inherits its GL state
        pool = ProcessPoolExecutor(
            min(self.workers, len(jobs)),
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_pool_worker,
            initargs=(os.getpid(),),
        )
        try:
            with _one_thread_per_library():  # the workers spawn during the first submits
                pending: dict[Future[Any], int] = {
                    pool.submit(fn, *j): i for i, j in enumerate(jobs)
                }
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in sorted(done, key=pending.__getitem__):
                    i = pending.pop(future)
                    try:
                        result = future.result()
                    except Exception as e:
                        name_cell(e, fn, jobs[i])
                        raise
                    yield i, result
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


PARENT_CHECK_S = 1.0
"""How often (s) a pool worker checks that the process that started it is still alive."""


def _pool_worker(parent_pid: int) -> None:
    """A pool worker's initializer: one render thread, and an exit (status 1) within
    `PARENT_CHECK_S` of its parent's death. Killed with SIGTERM or SIGKILL, a parent cannot shut
    its pool down, and its workers would go on computing cells nobody collects."""
    one_render_thread()

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(PARENT_CHECK_S)
        os._exit(1)

    threading.Thread(target=watch, name="mars-parent-watch", daemon=True).start()


THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
"""Set to 1 for spawned workers (unless the user set them): each cell is one process, and N
workers each starting a BLAS thread per core oversubscribe the machine (Ray does the same)."""


@contextlib.contextmanager
def _one_thread_per_library() -> Iterator[None]:
    added = [v for v in THREAD_VARIABLES if v not in os.environ]
    for v in added:
        os.environ[v] = "1"
    try:
        yield
    finally:
        for v in added:
            os.environ.pop(v, None)


@dataclass(frozen=True)
class RayEngine:
    """Cells as Ray tasks, at most `workers` at once, on the cluster `address` names ("auto":
    the one RAY_ADDRESS names, else a new local Ray with `workers` CPUs)."""

    address: str
    workers: int

    def run(
        self, fn: Callable[..., Any], jobs: Sequence[tuple[Any, ...]]
    ) -> Iterator[tuple[int, Any]]:
        if not jobs:
            return
        ray = start_ray(self.address, self.workers)
        task = ray.remote(num_cpus=1)(fn)
        pending: dict[Any, int] = {}
        next_job = 0
        try:
            while pending or next_job < len(jobs):
                while next_job < len(jobs) and len(pending) < self.workers:
                    pending[task.remote(*jobs[next_job])] = next_job
                    next_job += 1
                done, _ = ray.wait(list(pending), num_returns=1)
                i = pending.pop(done[0])
                try:
                    result = ray.get(done[0])
                except Exception as e:
                    name_cell(e, fn, jobs[i])
                    raise
                yield i, result
        finally:
            for ref in pending:
                ray.cancel(ref)


def check_ray_address(address: str) -> str:
    """`address` if it is "auto", HOST:PORT or ray://HOST:PORT; MarsError otherwise."""
    if address == "auto" or _ADDRESS.fullmatch(address):
        return address
    raise MarsError(
        f"--ray {address!r}: write auto (a local Ray, or the cluster RAY_ADDRESS names) or a "
        "cluster address HOST:PORT or ray://HOST:PORT"
    )


def start_ray(address: str, workers: int) -> Any:
    """The `ray` module, connected (once per process) to the cluster of `address` (see
    RayEngine). MarsError when Ray is not installed or does not start."""
    try:
        import ray
    except ImportError:
        raise MarsError(RAY_EXTRA) from None
    if ray.is_initialized():
        return ray
    runtime_env = {"env_vars": {"LP_NUM_THREADS": "1"}}  # as one_render_thread does
    env_address = os.environ.get("RAY_ADDRESS")
    target = env_address if address == "auto" else address
    if target and _ADDRESS.fullmatch(target):
        _probe(address, target)
    try:
        if address == "auto" and not env_address:
            ray.init(
                address="local",
                num_cpus=workers,
                include_dashboard=False,
                runtime_env=runtime_env,
                logging_level=logging.ERROR,
                log_to_driver=False,
            )
        else:
            ray.init(
                address=env_address if address == "auto" else address,
                runtime_env=runtime_env,
                logging_level=logging.ERROR,
                log_to_driver=False,
            )
    except Exception as e:
        first = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise MarsError(f"--ray {address}: Ray did not start: {first}") from None
    return ray


def _probe(flag: str, address: str, timeout_s: float = 5.0) -> None:
    """MarsError unless something accepts a TCP connection at `address` within `timeout_s`
    (Ray itself retries an unreachable cluster for minutes)."""
    host, _, port = address.removeprefix("ray://").rpartition(":")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s).close()
    except OSError as e:
        raise MarsError(
            f"--ray {flag}: no Ray cluster answers at {address} ({e.strerror or e}); start one "
            "there (ray start --head) or pass --ray auto for a local Ray"
        ) from None


@dataclass(frozen=True)
class CellRunner:
    """A Runner over `engine`, with an optional cell cache and progress bar."""

    engine: Engine
    cache: CellCache | None = None
    progress: bool = False

    @property
    def workers(self) -> int:
        return self.engine.workers

    def map(
        self, fn: Callable[..., T], jobs: Sequence[tuple[Any, ...]], *, label: str = ""
    ) -> list[T]:
        results: list[Any] = [None] * len(jobs)
        keys = [self.cache.key(fn, j) for j in jobs] if self.cache else []
        todo = list(range(len(jobs)))
        if self.cache is not None:
            docs = [self.cache.load(k) for k in keys]
            for i, doc in enumerate(docs):
                if doc is not None:
                    results[i] = doc["result"]
            todo = [i for i, doc in enumerate(docs) if doc is None]
        cached = len(jobs) - len(todo)
        with CellProgress(label, len(jobs), cached, self.progress) as bar:
            for n, result in self.engine.run(fn, [jobs[i] for i in todo]):
                i = todo[n]
                if self.cache is not None:
                    result = self.cache.store(keys[i], fn, jobs[i], result)
                results[i] = result
                bar.advance()
        return results


def make_runner(
    workers: int = 1,
    *,
    ray: str | None = None,
    cache_dir: Path | None = None,
    progress: bool = False,
) -> Runner:
    """A runner of `workers` cells at once: in this process (1), on a local process pool, or
    on Ray when `ray` is "auto" or a cluster address. `cache_dir` keeps finished cells (and
    skips them on a rerun); `progress` shows a bar on stderr when it is a terminal. MarsError
    for workers < 1, a malformed `ray` address or Ray not installed; Ray itself starts at the
    first map (MarsError if it cannot)."""
    if workers < 1:
        raise MarsError(f"--workers {workers}: run at least 1 cell at once")
    engine: Engine
    if ray is not None:
        if importlib.util.find_spec("ray") is None:
            raise MarsError(RAY_EXTRA)
        engine = RayEngine(check_ray_address(ray), workers)
    elif workers > 1:
        engine = PoolEngine(workers)
    else:
        engine = SerialEngine()
    cache = CellCache(cache_dir) if cache_dir is not None else None
    return CellRunner(engine, cache, progress)
