"""`mars eval paper`: the paper's Tables II, III and IV regenerated on our simulator, beside
the paper's own figures (`eval.paper_figures`), with confidence intervals (`eval.stats`).

- Table II (with/without monitor): `planner_only`, `no_monitor` (planner + memory) and `mars`
  on every Table II row; Table III (with/without memory): `no_memory` and `mars` on Close
  Drawer and the concave box. Each row runs the paper's trial count (5, 7 or 10) × every seed,
  each (row, variant, seed) from an empty memory (`eval.table2.run`; a `mars` cell both
  tables need runs once). S_R pools every trial of every seed, with its Wilson interval; T_S
  is the mean over seeds, with a seeded bootstrap interval over seeds.
- Table IV (LH-MTLC): `eval.lh_mtlc.run` on the first 21 of CALVIN's 1000 5-task chains
  (three times the paper's 5 and 7; the chains are CALVIN's fixed list, so seeds do not
  apply), after its learning phase; per position the share of chains completed that far,
  with its Wilson interval, and the average length with a bootstrap interval over chains.

Every table carries its agents (ours: offline, rule-based, not a language model) and its
perception record; `--quick` (1 trial, seed 0, 2 chains) is a smoke run, not the protocol.
"""

from __future__ import annotations

import importlib
import json
import statistics
import time
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from types import ModuleType
from typing import Any

from mars_skills.errors import MarsError
from mars_skills.eval import paper_figures as pf
from mars_skills.eval.paper_page import to_html, to_markdown
from mars_skills.eval.stats import bootstrap_ci, wilson
from mars_skills.sensing import Sensing, perceived_with

TABLES = (2, 3, 4)
QUICK_TRIALS, QUICK_CHAINS = 1, 2
CHAINS = 3 * max(c.chains for c in pf.TABLE_IV.values())  # 21: three times the paper's 7
LH_MTLC_ROBOT = "ur10e"  # the CALVIN rows' gripper arm
BOOTSTRAP_SEED = 0
OUR_AGENTS = "offline (rule-based, not a language model)"

__all__ = ["TABLES", "import_lh_mtlc", "run", "to_html", "to_markdown", "write"]


def import_lh_mtlc() -> ModuleType:
    """`mars_skills.eval.lh_mtlc`; MarsError (one line) when this version does not have it."""
    try:
        return importlib.import_module("mars_skills.eval.lh_mtlc")
    except ImportError as e:
        raise MarsError(
            f"Table IV needs the LH-MTLC benchmark (mars_skills.eval.lh_mtlc), which cannot be "
            f"imported here ({e}); run --tables 2,3 for now"
        ) from None


def _interval(ci: tuple[float, float]) -> list[float]:
    return [round(ci[0], 4), round(ci[1], 4)]


def _ours(cells: list[dict[str, Any]]) -> dict[str, Any]:
    """Our figures for one (row, variant) over its seeds' cells."""
    outcomes = [ok for c in sorted(cells, key=lambda c: c["seed"]) for ok in c["per_trial_success"]]
    successes, n = outcomes.count(True), len(outcomes)
    t_s = [float(c["T_S"]) for c in sorted(cells, key=lambda c: c["seed"])]
    return {
        "S_R": successes / n if n else None,
        "S_R_ci": _interval(wilson(successes, n)),
        "successes": successes,
        "trials": n,
        "T_S": statistics.mean(t_s),
        "T_S_ci": _interval(bootstrap_ci(t_s, seed=BOOTSTRAP_SEED)),
        "T_S_per_seed": t_s,
    }


def _table(
    title: str,
    rows: Sequence[pf.PaperRow],
    mean: dict[str, pf.PaperCell],
    labels: dict[str, str],
    cells: dict[tuple[str, str], list[dict[str, Any]]],
    robots: dict[str, str],
    trials: dict[str, int],
) -> dict[str, Any]:
    out_rows: list[dict[str, Any]] = []
    for r in rows:
        out_rows.append(
            {
                "task": r.task,
                "robot": f"{robots[r.task]} (sim)",
                "paper_robot": r.robot,
                "trials_per_seed": trials[r.task],
                "paper_trials": r.trials,
                "variants": {
                    v: {"ours": _ours(cells[(r.task, v)]), "paper": asdict(r.cells[v])}
                    for v in labels
                },
            }
        )
    means: dict[str, dict[str, Any]] = {}
    for v in labels:
        s_r = [row["variants"][v]["ours"]["S_R"] for row in out_rows]
        t_s = [row["variants"][v]["ours"]["T_S"] for row in out_rows]
        means[v] = {
            "ours": {
                "S_R": statistics.mean(s_r),
                "S_R_ci": _interval(bootstrap_ci(s_r, seed=BOOTSTRAP_SEED)),
                "T_S": statistics.mean(t_s),
                "T_S_ci": _interval(bootstrap_ci(t_s, seed=BOOTSTRAP_SEED)),
            },
            "paper": asdict(mean[v]),
        }
    return {"title": title, "variants": labels, "rows": out_rows, "mean": means}


def _mean_of(rows: Sequence[pf.PaperRow]) -> dict[str, pf.PaperCell]:
    """The paper's mean over some of its rows (its printed mean covers all of them)."""
    return {
        v: pf.PaperCell(
            statistics.mean(r.cells[v].T_S for r in rows),
            statistics.mean(r.cells[v].S_R for r in rows),
        )
        for v in rows[0].cells
    }


def _run_rows(
    wanted: dict[str, set[str]],
    trials: dict[str, int],
    seeds: tuple[int, ...],
    workers: int,
    sensing: Sensing,
    engine: dict[str, Any],
) -> tuple[dict[tuple[str, str], list[dict[str, Any]]], dict[str, str], list[dict[str, Any]]]:
    """Run each row's wanted variants, grouped into one `table2.run` per (trial count,
    variants); returns the cells by (row, variant), each row's robot, and the raw results.
    `engine`: `ray`, `cache_dir` and `progress` for the runner (`eval.runner.make_runner`)."""
    from mars_skills.eval import table2

    groups: dict[tuple[int, tuple[str, ...]], list[str]] = {}
    for task, names in wanted.items():
        key = (trials[task], tuple(v for v in table2.VARIANTS if v in names))
        groups.setdefault(key, []).append(task)
    cells: dict[tuple[str, str], list[dict[str, Any]]] = {}
    robots = {r.name: r.robot for r in table2.TABLE_II}
    raw = []
    for (n, variants), tasks in groups.items():
        result = table2.run(
            trials=n,
            seeds=seeds,
            variants=variants,
            workers=workers,
            tasks=tasks,
            sensing=sensing,
            **engine,
        )
        raw.append(result)
        for c in result["cells"]:
            cells.setdefault((c["task"], c["variant"]), []).append(c)
    return cells, robots, raw


def _table_iv(
    chains: int, quick: bool, workers: int, sensing: Sensing, engine: dict[str, Any]
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Table IV from `lh_mtlc.run` (our figures beside the paper's), and its raw result.
    `quick` learns only the tasks the chains hold."""
    lh = import_lh_mtlc()
    kwargs: dict[str, Any] = {}
    if quick:
        from mars_skills.eval import calvin_chains

        tasks = {t for c in calvin_chains.chains()[:chains] for t in c.tasks}
        kwargs["learn_tasks"] = sorted(tasks)
    raw = lh.run(
        chains=chains,
        variants=tuple(pf.TABLE_IV_VARIANTS),
        robot=LH_MTLC_ROBOT,
        workers=workers,
        sensing=sensing,
        **engine,
        **kwargs,
    )
    return table_iv(raw), raw


def table_iv(raw: dict[str, Any]) -> dict[str, Any]:
    """Table IV of an `lh_mtlc.run` result: per variant the share of chains completed up to
    each length (Wilson intervals: from each chain's completed length where `results` has
    them, else from share × chains) and the average length (bootstrap over chains)."""
    variants = {}
    for v, label in pf.TABLE_IV_VARIANTS.items():
        got = raw["variants"].get(v)
        if got is None:
            continue
        results = [int(x) for x in got.get("results") or []]
        n = len(results) or int(raw["chains"])
        shares = [float(p) for p in got["success_by_position"]]
        counts = (
            [sum(r >= k + 1 for r in results) for k in range(len(shares))]
            if results
            else [round(p * n) for p in shares]
        )
        paper = pf.TABLE_IV[v]
        variants[v] = {
            "label": label,
            "ours": {
                "success_by_position": shares,
                "success_by_position_ci": [_interval(wilson(k, n)) for k in counts],
                "avg_len": float(got["avg_len"]),
                "avg_len_ci": _interval(
                    bootstrap_ci(results, seed=BOOTSTRAP_SEED)
                    if results
                    else (float(got["avg_len"]),) * 2
                ),
                "chains": n,
                "per_task": got.get("per_task", {}),
            },
            "paper": {
                "success_by_position": list(paper.success_by_position),
                "avg_len": paper.avg_len,
                "chains": paper.chains,
            },
        }
    return {
        "title": "Table IV: MARS LH-MTLC results on CALVIN (5-task chains)",
        "robot": raw.get("robot", LH_MTLC_ROBOT),
        "chains": raw["chains"],
        "agents": raw.get("agents", OUR_AGENTS),
        "perception": raw.get("perception"),
        "learning": raw.get("learning"),
        "variants": variants,
    }


def run(
    tables: Sequence[int] = TABLES,
    *,
    quick: bool = False,
    seeds: tuple[int, ...] = (0, 100, 200),
    workers: int = 1,
    sensing: Sensing = Sensing(),  # noqa: B008 (frozen)
    tasks: Sequence[str] | None = None,
    chains: int | None = None,
    ray: str | None = None,
    cache_dir: Path | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """The tables asked for (numbers of `TABLES`), as described in the module's docstring;
    `quick` runs 1 trial per row, seed 0 and 2 chains. `workers` goes to the benchmarks.
    `tasks` (Table II row names) keeps only those rows of Tables II and III; their means are
    then over those rows, the paper's too. `chains`: Table IV's (default `CHAINS`, quick 2).
    `ray`, `cache_dir` and `progress` go to every benchmark's runner: with a cache, a rerun
    after an interruption runs only the cells not yet kept."""
    engine: dict[str, Any] = {"ray": ray, "cache_dir": cache_dir, "progress": progress}
    t0 = time.perf_counter()
    if quick:
        seeds = (0,)
    keep = set(tasks) if tasks is not None else None
    rows_ii = tuple(r for r in pf.TABLE_II if keep is None or r.task in keep)
    rows_iii = tuple(r for r in pf.TABLE_III if keep is None or r.task in keep)
    trials = {r.task: QUICK_TRIALS if quick else r.trials for r in (*rows_ii, *rows_iii)}
    wanted: dict[str, set[str]] = {}
    if 2 in tables:
        for r in rows_ii:
            wanted.setdefault(r.task, set()).update(pf.TABLE_II_VARIANTS)
    if 3 in tables:
        for r in rows_iii:
            wanted.setdefault(r.task, set()).update(pf.TABLE_III_VARIANTS)
    out: dict[str, Any] = {
        "benchmark": "paper",
        "agents": OUR_AGENTS,
        "paper_agents": pf.PAPER_AGENTS,
        "quick": quick,
        "seeds": list(seeds),
        "tables": {},
        "raw": {},
    }
    records = []
    if wanted:
        cells, robots, raw = _run_rows(wanted, trials, seeds, workers, sensing, engine)
        records += [r["perception"] for r in raw]
        perception = perceived_with([r["perception"] for r in raw], sensing)
        out["raw"]["table2"] = raw
        if 2 in tables and rows_ii:
            t = _table(
                "Table II: MARS ablation with and without monitor agent",
                rows_ii,
                pf.TABLE_II_MEAN if len(rows_ii) == len(pf.TABLE_II) else _mean_of(rows_ii),
                pf.TABLE_II_VARIANTS,
                cells,
                robots,
                trials,
            )
            out["tables"]["II"] = {**t, "agents": OUR_AGENTS, "perception": perception}
        if 3 in tables and rows_iii:
            t = _table(
                "Table III: MARS ablation with and without memory",
                rows_iii,
                pf.TABLE_III_MEAN if len(rows_iii) == len(pf.TABLE_III) else _mean_of(rows_iii),
                pf.TABLE_III_VARIANTS,
                cells,
                robots,
                trials,
            )
            out["tables"]["III"] = {**t, "agents": OUR_AGENTS, "perception": perception}
    if 4 in tables:
        n = chains or (QUICK_CHAINS if quick else CHAINS)
        iv, raw_iv = _table_iv(n, quick, workers, sensing, engine)
        out["tables"]["IV"] = iv
        out["raw"]["lh_mtlc"] = raw_iv
        if raw_iv.get("perception"):
            records.append(raw_iv["perception"])
    out["perception"] = perceived_with(records, sensing)
    out["wall_s"] = round(time.perf_counter() - t0, 2)
    return out


def write(result: dict[str, Any], out_dir: Path) -> list[Path]:
    """Write paper.json, paper.md and paper.html into `out_dir` (created); their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / "paper.json", out_dir / "paper.md", out_dir / "paper.html"]
    paths[0].write_text(json.dumps(result, indent=1), encoding="utf-8")
    paths[1].write_text(to_markdown(result), encoding="utf-8")
    paths[2].write_text(to_html(result), encoding="utf-8")
    return paths
