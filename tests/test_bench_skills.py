"""`mars bench skills`: cases from benchmark.json, one real seeded trial, and bad files."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from mars_skills.bench import skills as bench
from mars_skills.cli import app
from mars_skills.errors import MarsError

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "skills"


def _folder(tmp_path: Path, cases: list[dict]) -> Path:
    shutil.copy(EXAMPLES / "tabletop" / "pick_cube.json", tmp_path / "pick_cube.json")
    (tmp_path / "benchmark.json").write_text(json.dumps({"cases": cases}), encoding="utf-8")
    return tmp_path


def test_one_case_runs_seeded_and_reports_success_and_speed(tmp_path):
    case = {"task": "lift_cube", "scene": "tabletop", "document": "pick_cube.json"}
    folder = _folder(tmp_path, [case | {"robots": ["ur10"]}])
    result = bench.run(folder, trials=1)
    (row,) = result["rows"]
    assert (row["task"], row["robot"], row["seed"]) == ("lift_cube", "ur10", 0)
    assert row["success"] is True
    (summary,) = result["summary"]
    assert summary["success_rate"] == 1.0 and summary["real_time_factor"] > 0
    assert set(result["physics_only_rtf"]) == {"before", "after"}
    again = bench.run(folder, trials=1)["rows"][0]
    assert again["sim_s"] == row["sim_s"] and again["statuses"] == row["statuses"]


def test_a_bad_benchmark_file_is_one_clear_error(tmp_path):
    folder = _folder(tmp_path, [{"task": "lift_cube", "scene": "tabletop"}])
    with pytest.raises(MarsError, match=r"benchmark.json: not a benchmark file"):
        bench.load_cases(folder)
    empty = tmp_path / "empty"
    empty.mkdir()
    result = CliRunner().invoke(app, ["bench", "skills", "--skills", str(empty)])
    assert result.exit_code == 2
    assert "no benchmark.json here or below" in result.output
    assert "Traceback" not in result.output
