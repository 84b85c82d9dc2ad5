"""`mars bench memory`: retrieval top-1 accuracy on a fixed library, and search latency at scale.

The library (benchmark.json, shipped with the package): 36 skills as the monitor would have
written them across the paper's task families — CALVIN drawer, sliding door, button, switch,
blocks (lift, stack, unstack, push, rotate, place in drawer or cabinet) and tabletop cube,
pad, concave box and basket — on the three embodiments, with learning instructions, target
descriptors and success statistics (one refined variant linked to its parent, one failed
top grasp). No cup, bowl or tumbler skill is stored: those queries test transfer to a new
object, whose right answer is a side-grasp skill learned on the open concave box.

Each of the 25 queries names its right answer and what it tests: "direct" (the skill's own
words), "synonym" (other words: shut, grab, brick, lamp, bin...), "transfer" (a new object,
matched by geometry), "embodiment" (robots' versions of one skill) and "reliability" (the
success rate decides). Queries run against a real store in a temporary directory.

Latency: `n` records generated from the library (names, words, offsets, extents, robots and
statistics varied, seeded) and written to a temporary directory. "cold" is a fresh
`SkillMemory` reading and validating every document plus building the index; "warm" search
times (median, p90) are over the queries repeated 20 times through the store, with the index
cached: each search checks the directory for changes (one stat; a full listing of every file
once a second, counted in `full_rescans_during_warm_search` and timed alone in
`full_listing_scan`); `ranking_only` is the search on a built `SkillIndex`. The process is
pinned to one CPU core where the platform allows.
"""

from __future__ import annotations

import json
import os
import platform
import tempfile
import time
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from mars_skills.memory.record import ObjectDescriptor, SkillRecord, SkillStats
from mars_skills.memory.retrieval import SkillIndex, Weights, search
from mars_skills.memory.store import SkillMemory
from mars_skills.skill import Skill

DATA_FILE = "benchmark.json"
_FILLER_TEXT = """carefully slowly gently quickly again then table surface edge corner robot arm
gripper approach retreat hold release align centre above below beside near far short long"""
_FILLER = tuple(_FILLER_TEXT.split())


@dataclass(frozen=True)
class BenchSkill:
    key: str
    record: SkillRecord


@dataclass(frozen=True)
class Query:
    instruction: str
    expected: str  # a BenchSkill key
    kind: str  # direct | synonym | transfer | embodiment | reliability
    target: ObjectDescriptor | None
    embodiment: str | None


@dataclass(frozen=True)
class Benchmark:
    library: tuple[BenchSkill, ...]
    queries: tuple[Query, ...]


def load() -> Benchmark:
    """The library as records (parents linked) and the queries, from benchmark.json."""
    text = resources.files("mars_skills.memory").joinpath(DATA_FILE).read_text("utf-8")
    data = json.loads(text)
    objects = {k: ObjectDescriptor.model_validate(v) for k, v in data["objects"].items()}
    ids: dict[str, str] = {}
    library = []
    for e in data["library"]:
        skill = Skill.model_validate(e["skill"])
        stats = SkillStats(
            attempts=e["attempts"],
            successes=e["successes"],
            created_at=skill.provenance.created_at,
            last_used=skill.provenance.created_at,
            embodiments=(skill.provenance.embodiment,),
        )
        parent = ids[e["parent"]] if e["parent"] else None
        record = SkillRecord.new(skill, objects[e["object"]], parent, stats)
        ids[e["key"]] = record.id
        library.append(BenchSkill(e["key"], record))
    queries = tuple(
        Query(
            q["instruction"],
            q["expected"],
            q["kind"],
            objects[q["object"]] if q["object"] else None,
            q["embodiment"],
        )
        for q in data["queries"]
    )
    return Benchmark(tuple(library), queries)


def accuracy(bench: Benchmark | None = None, weights: Weights | None = None) -> dict[str, Any]:
    """Top-1 accuracy of `search` over the queries, overall and per kind, with every miss."""
    bench = bench or load()
    weights = weights or Weights()
    key_of = {b.record.id: b.key for b in bench.library}
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="mars-memory-bench-") as tmp:
        memory = SkillMemory(Path(tmp))
        memory.put_many([b.record for b in bench.library], durable=False)
        for q in bench.queries:
            hits = search(memory, q.instruction, q.target, q.embodiment, k=3, weights=weights)
            got = [key_of[h.record.id] for h in hits]
            rows.append(
                {
                    "instruction": q.instruction,
                    "target": q.target.label if q.target else None,
                    "embodiment": q.embodiment,
                    "kind": q.kind,
                    "expected": q.expected,
                    "top3": got,
                    "ok": bool(got) and got[0] == q.expected,
                    "reason": hits[0].reason if hits else "",
                }
            )
    by_kind: dict[str, list[bool]] = {}
    for r in rows:
        by_kind.setdefault(r["kind"], []).append(r["ok"])
    return {
        "skills": len(bench.library),
        "queries": len(rows),
        "top1_accuracy": round(sum(r["ok"] for r in rows) / len(rows), 4),
        "by_kind": {k: round(sum(v) / len(v), 4) for k, v in sorted(by_kind.items())},
        "misses": [r for r in rows if not r["ok"]],
        "results": rows,
    }


ABLATIONS = {
    "without_object": {"object": 0.0},
    "without_success": {"success": 0.0},
    "without_embodiment": {"embodiment": 0.0},
    "without_top_grasp_rule": {"top_grasp_on_open_top": 1.0},
    "text_only": {"object": 0.0, "success": 0.0, "embodiment": 0.0, "top_grasp_on_open_top": 1.0},
}


def ablations(bench: Benchmark | None = None) -> dict[str, float]:
    """Top-1 accuracy with parts of the score switched off (what each part contributes)."""
    bench = bench or load()
    return {
        name: accuracy(bench, replace(Weights(), **change))["top1_accuracy"]
        for name, change in ABLATIONS.items()
    }


def synthetic_records(bench: Benchmark, n: int, seed: int = 0) -> list[SkillRecord]:
    """`n` distinct records varied from the library (see the module docstring)."""
    rng = np.random.default_rng(seed)
    robots = ("ur10", "ur10e", "rebel")
    out = []
    for i in range(n):
        base = bench.library[i % len(bench.library)].record
        doc = base.skill.model_dump(mode="json")
        words = " ".join(rng.choice(_FILLER, size=4))
        doc["name"] = f"{doc['name']}_v{i}"
        doc["description"] = f"{doc['description']} {words}"
        for wp in doc["controller"]["inputs"]["waypoints"]:
            wp["offset_m"] = [round(v + float(rng.normal(0.0, 0.01)), 4) for v in wp["offset_m"]]
        doc["provenance"]["embodiment"] = str(rng.choice(robots))
        target = base.target
        if target.extents_m is not None:
            e = np.asarray(target.extents_m) * np.exp(rng.normal(0.0, 0.2, 3))
            target = target.model_copy(update={"extents_m": tuple(float(x) for x in e)})
        attempts = int(rng.integers(0, 20))
        stats = SkillStats(
            attempts=attempts,
            successes=int(rng.binomial(attempts, 0.7)),
            embodiments=(doc["provenance"]["embodiment"],),
        )
        out.append(SkillRecord.new(Skill.model_validate(doc), target, None, stats))
    return out


def _ms(samples_s: list[float]) -> dict[str, float]:
    ms = 1000.0 * np.asarray(samples_s)
    return {
        "median_ms": round(float(np.median(ms)), 3),
        "p90_ms": round(float(np.percentile(ms, 90)), 3),
    }


def _pin_one_core() -> int | None:
    if not hasattr(os, "sched_setaffinity"):
        return None
    core = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {core})
    return core


def latency(n: int = 10_000, rounds: int = 20, seed: int = 0) -> dict[str, Any]:
    """Cold index build and warm search times over `n` generated records."""
    bench = load()
    previous = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    core = _pin_one_core()
    try:
        records = synthetic_records(bench, n, seed)
        with tempfile.TemporaryDirectory(prefix="mars-memory-bench-") as tmp:
            SkillMemory(Path(tmp)).put_many(records, durable=False)
            memory = SkillMemory(Path(tmp))
            t0 = time.perf_counter()
            listing = memory.list()
            t1 = time.perf_counter()
            index = memory.derived("retrieval.SkillIndex/BM25.fit", lambda rs: SkillIndex(rs))
            t2 = time.perf_counter()
            queries = [q for _ in range(rounds) for q in bench.queries]
            search(memory, "warm up", None, "ur10", k=5)
            scans_before = memory.full_scans
            warm, check, rank = [], [], []
            for q in queries:
                t = time.perf_counter()
                search(memory, q.instruction, q.target, q.embodiment, k=5)
                warm.append(time.perf_counter() - t)
            rescans = memory.full_scans - scans_before
            for q in queries:
                t = time.perf_counter()
                search(index, q.instruction, q.target, q.embodiment, k=5)
                rank.append(time.perf_counter() - t)
            for _ in range(20):
                t = time.perf_counter()
                memory.list()
                check.append(time.perf_counter() - t)
    finally:
        if previous is not None:
            os.sched_setaffinity(0, previous)
    return {
        "records": len(listing.records),
        "searches": len(warm),
        "k": 5,
        "cold_read_validate_s": round(t1 - t0, 3),
        "cold_index_build_s": round(t2 - t1, 3),
        "warm_search": _ms(warm),
        "full_rescans_during_warm_search": rescans,
        "full_listing_scan": _ms(check),
        "ranking_only": _ms(rank),
        "pinned_core": core,
    }


def run(n: int = 10_000, seed: int = 0) -> dict[str, Any]:
    """Both benchmarks and the machine they ran on (JSON-ready)."""
    return {
        "retrieval": accuracy(),
        "retrieval_ablations": ablations(),
        "latency": latency(n=n, seed=seed),
        "machine": {
            "python": platform.python_version(),
            "cpu": platform.processor() or platform.machine(),
        },
    }
