"""`mars eval paper`: the statistics, the transcribed paper figures, Table IV's rendering from
an `lh_mtlc.run`-shaped result, and the tables from a small real Table II run."""

from __future__ import annotations

import json
import math
import re
import statistics
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import binomtest

from mars_skills.cli import main
from mars_skills.eval import paper
from mars_skills.eval import paper_figures as pf
from mars_skills.eval.stats import Z_95, bootstrap_ci, wilson


def _mars(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as done:
        main(list(args))
    captured = capsys.readouterr()
    return int(done.value.code or 0), captured.out, captured.err


# ---------------------------------------------------------------- statistics


@pytest.mark.parametrize(("k", "n"), [(0, 10), (7, 10), (10, 10), (3, 7), (1, 1), (24, 30)])
def test_wilson_matches_scipy(k: int, n: int) -> None:
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    lo, hi = wilson(k, n, Z_95)
    assert lo == pytest.approx(ci.low, abs=1e-9) and hi == pytest.approx(ci.high, abs=1e-9)


def test_wilson_known_values_and_edges() -> None:
    # textbook values (z = 1.96): 0/10 -> [0, 0.2775]; 7/10 -> [0.3968, 0.8922]
    assert wilson(0, 10, 1.96) == (0.0, pytest.approx(0.2775, abs=1e-4))
    assert wilson(7, 10, 1.96) == (pytest.approx(0.3968, abs=1e-4), pytest.approx(0.8922, abs=1e-4))
    assert wilson(10, 10)[1] == 1.0 and wilson(0, 0) == (0.0, 1.0)
    lo, hi = wilson(5, 10)
    assert lo + hi == pytest.approx(1.0)  # symmetric about 1/2
    with pytest.raises(ValueError):
        wilson(11, 10)


def test_bootstrap_is_seeded_and_brackets_the_statistic() -> None:
    values = [0.0, 1.0, 1.0, 3.0, 10.0, 2.0]
    a = bootstrap_ci(values, seed=3)
    assert a == bootstrap_ci(values, seed=3)
    assert a != bootstrap_ci(values, seed=4)
    assert a[0] <= statistics.mean(values) <= a[1]
    assert min(values) <= a[0] and a[1] <= max(values)
    med = bootstrap_ci(values, stat=np.median, seed=0)
    assert med[0] <= 1.5 <= med[1]
    assert bootstrap_ci([2.0]) == (2.0, 2.0) and bootstrap_ci([4.0, 4.0]) == (4.0, 4.0)
    assert all(math.isnan(v) for v in bootstrap_ci([]))


# ---------------------------------------------------------------- the paper's figures


def test_transcribed_rows_reproduce_the_papers_means() -> None:
    for rows, means in ((pf.TABLE_II, pf.TABLE_II_MEAN), (pf.TABLE_III, pf.TABLE_III_MEAN)):
        for v, mean in means.items():
            assert statistics.mean(r.cells[v].S_R for r in rows) == pytest.approx(
                mean.S_R, abs=0.01
            )
            assert statistics.mean(r.cells[v].T_S for r in rows) == pytest.approx(
                mean.T_S, abs=0.01
            )
    for r in (*pf.TABLE_II, *pf.TABLE_III):  # each S_R is a whole number of its trials
        for cell in r.cells.values():
            assert cell.S_R * r.trials == pytest.approx(round(cell.S_R * r.trials), abs=0.05)
            assert 0 <= cell.T_S <= r.trials
    for chains in pf.TABLE_IV.values():  # avg. length = the sum of the per-position shares
        assert sum(chains.success_by_position) == pytest.approx(chains.avg_len, abs=0.06)


# ---------------------------------------------------------------- Table IV rendering


def _lh_result() -> dict:
    """A result of the shape `lh_mtlc.run` returns."""
    mars = [5, 4, 4, 3, 2, 5, 1]
    plain = [5, 3, 1, 0, 2, 4, 1]

    def variant(results: list[int]) -> dict:
        return {
            "avg_len": statistics.mean(results),
            "success_by_position": [sum(r > k for r in results) / len(results) for k in range(5)],
            "per_task": {"open_drawer": {"successes": 3, "attempts": 4}},
            "results": results,
        }

    return {
        "benchmark": "lh_mtlc",
        "agents": "offline (rule-based, not a language model)",
        "perception": {
            "segmenter": "sim",
            "noise": "none",
            "graph": "perception",
            "label": "sim segmenter, no noise",
        },
        "chains": 7,
        "robot": "ur10e",
        "learning": {"tasks": 34},
        "variants": {"mars": variant(mars), "no_monitor": variant(plain)},
        "wall_s": 1.0,
    }


def test_table_iv_intervals_and_pages_from_an_lh_mtlc_result(tmp_path: Path) -> None:
    iv = paper.table_iv(_lh_result())
    mars = iv["variants"]["mars"]["ours"]
    assert mars["chains"] == 7 and mars["avg_len"] == pytest.approx(24 / 7)
    assert mars["success_by_position_ci"][4] == pytest.approx(list(wilson(2, 7)), abs=1e-4)
    assert mars["avg_len_ci"][0] <= 24 / 7 <= mars["avg_len_ci"][1]
    assert iv["variants"]["mars"]["paper"]["avg_len"] == 3.6
    result = {
        "benchmark": "paper",
        "agents": paper.OUR_AGENTS,
        "paper_agents": pf.PAPER_AGENTS,
        "perception": iv["perception"],
        "quick": True,
        "seeds": [0],
        "tables": {"IV": iv},
        "wall_s": 2.0,
    }
    written = paper.write(result, tmp_path)
    md = (tmp_path / "paper.md").read_text(encoding="utf-8")
    assert "| MARS (ours, 7 chains) | 100% [" in md and "| MARS (paper, 5 chains) | 100% |" in md
    assert "offline (rule-based, not a language model)" in md and "sim segmenter, no noise" in md
    page = (tmp_path / "paper.html").read_text(encoding="utf-8")
    assert "http" not in page and "<script" not in page
    svgs = [ET.fromstring(s) for s in re.findall(r"<svg.*?</svg>", page, re.S)]
    assert len(svgs) == 1
    lines = [p for p in svgs[0].iter("polyline")]
    assert len(lines) == 2 and all(len(p.attrib["points"].split()) == 5 for p in lines)
    assert len(list(svgs[0].iter("circle"))) == 2 * 5  # the paper's points
    assert json.loads(written[0].read_text())["tables"]["IV"]["chains"] == 7


def test_table_iv_without_lh_mtlc_is_one_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "mars_skills.eval.lh_mtlc", None)  # not importable
    code, _, err = _mars(
        capsys, "eval", "paper", "--quick", "--tables", "4", "--out", str(tmp_path)
    )
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "lh_mtlc" in err and "--tables 2,3" in err
    assert not (tmp_path / "paper.json").exists()


def test_unknown_table_names_the_valid_ones(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    code, _, err = _mars(capsys, "eval", "paper", "--tables", "2,5", "--out", str(tmp_path))
    assert code == 2 and "2, 3, 4" in err and len(err.strip().splitlines()) == 1


# ---------------------------------------------------------------- a small real run


def test_tables_from_a_small_real_table2_run(tmp_path: Path) -> None:
    """Table II for one row (the cube, UR10), every variant, 1 trial, seed 0: the
    end-to-end `--quick --tables 2` takes ~2 minutes on two cores, so the rows are cut. Run
    again with the same cache, it runs no cell and gives the same tables."""
    cache = tmp_path / "cells"
    result = paper.run((2, 3), quick=True, tasks=["Pick and Place Cube"], cache_dir=cache)
    kept = {f.name: f.read_bytes() for f in cache.glob("*.json")}
    assert len(kept) == 3  # one cell per variant
    again = paper.run((2, 3), quick=True, tasks=["Pick and Place Cube"], cache_dir=cache)
    assert {f.name: f.read_bytes() for f in cache.glob("*.json")} == kept
    assert again["tables"] == result["tables"]
    assert set(result["tables"]) == {"II"}  # Table III has no cube row
    t = result["tables"]["II"]
    assert t["agents"] == "offline (rule-based, not a language model)"
    assert t["perception"]["segmenter"] == "sim" and result["perception"]["label"]
    (row,) = t["rows"]
    assert row["paper_trials"] == 10 and row["trials_per_seed"] == 1
    for v in pf.TABLE_II_VARIANTS:
        ours = row["variants"][v]["ours"]
        assert ours["trials"] == 1 and ours["S_R"] == ours["successes"]
        assert ours["S_R_ci"] == pytest.approx(list(wilson(ours["successes"], 1)), abs=1e-4)
        assert row["variants"][v]["paper"] == {"T_S": 0, "S_R": 1.0}
    assert t["mean"]["mars"]["paper"] == {"T_S": 0, "S_R": 1.0}  # the mean of the rows run
    assert result["wall_s"] > 0
    paper.write(result, tmp_path)
    md = (tmp_path / "paper.md").read_text(encoding="utf-8")
    assert "| Pick and Place Cube | ur10 (sim) / UR10 (sim) | 1 / 10 | T_S |" in md
    assert "QUICK smoke run" in md
    page = (tmp_path / "paper.html").read_text(encoding="utf-8")
    assert "http" not in page
    svgs = [ET.fromstring(s) for s in re.findall(r"<svg.*?</svg>", page, re.S)]
    assert len(svgs) == 2  # S_R and T_S
    bars = [r for r in svgs[0].iter("rect") if r.attrib.get("class") == "bar"]
    assert len(bars) == 2 * 3 * 2  # (ours, paper) × 3 variants × (the row, the mean)
