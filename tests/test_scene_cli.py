"""`mars graph` and the graph benchmarks: JSON out, one clear line for a bad flag."""

from __future__ import annotations

import json

import typer
from typer.testing import CliRunner

from mars_skills.cli.common import bench_app
from mars_skills.cli.graph import graph
from mars_skills.scene import SceneGraph

app = typer.Typer()
app.command("graph")(graph)
app.add_typer(bench_app, name="bench")
runner = CliRunner()


def run(*args: str) -> tuple[int, str, str]:
    r = runner.invoke(app, list(args))
    return r.exit_code, r.stdout, r.stderr


def test_graph_json_is_the_versioned_document() -> None:
    code, out, _ = run("graph", "--scene", "tabletop", "--seed", "1", "--json")
    assert code == 0
    doc = json.loads(out)
    assert doc["scene"] == "tabletop" and doc["segmenter"] == "sim"
    g = SceneGraph.model_validate(doc["graph"])
    assert g.schema_version == 1 and "cube" in g.ids and g.relations
    assert doc["timings_ms"]["segment"] >= 0


def test_graph_truth_prints_the_comparison() -> None:
    code, out, _ = run(
        "graph", "--scene", "calvin", "--truth", "--json", "-c", "front", "-c", "side"
    )
    assert code == 0
    doc = json.loads(out)
    assert doc["cameras"] == ["front", "side"]
    assert doc["truth"]["source"] == "truth"
    assert doc["metrics"]["relation_precision"] == 1.0
    assert doc["metrics"]["articulation_accuracy"] == 1.0


def test_graph_text_output() -> None:
    code, out, _ = run("graph", "--scene", "tabletop", "--truth")
    assert code == 0
    assert "scene graph at t=0.00s" in out and "relation_recall" in out


def test_bad_segmenter_or_camera_is_one_clear_line() -> None:
    code, out, err = run("graph", "--segmenter", "yolo")
    assert code == 2
    text = out + err
    assert "yolo" in text and "sim" in text and "geometric" in text
    code, _, err = run("graph", "--camera", "nope")
    assert code == 2
    assert "unknown camera 'nope'" in err and "front" in err and "Traceback" not in err


def test_bench_graph_reports_every_stage() -> None:
    from mars_skills.bench import graph as bench

    result = bench.run(repeats=2, scenes=["tabletop"], segmenters=["sim"], pin=False)
    (row,) = result["results"]
    assert row["image_sizes"] == [[320, 240], [320, 240]]
    assert set(row["stages_ms_median"]) >= {"segment", "lift", "boxes", "relations", "grasps"}
    assert row["total_ms_median"] > 0 and row["nodes"] >= 5
