"""`mars memory ...` and `mars bench memory` on real temporary stores."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from mars_skills.cli.common import bench_app
from mars_skills.cli.memory import memory_app
from mars_skills.memory import SkillMemory
from mars_skills.scene.graph import ObjectNode, SceneGraph

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "skills"

# The command as `mars` mounts it (cli/__init__.py registers memory_app under "memory").
app = typer.Typer()
app.add_typer(memory_app, name="memory")
app.add_typer(bench_app, name="bench")
runner = CliRunner()


def run(*args: str, env: dict[str, str] | None = None) -> tuple[int, str, str]:
    r = runner.invoke(app, list(args), env=env)
    return r.exit_code, r.stdout, r.stderr


def one_error_line(code: int, stderr: str, *words: str) -> None:
    assert code == 2, stderr
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), stderr
    assert "Traceback" not in stderr
    for w in words:
        assert w in lines[0], (w, lines[0])


def skill_files() -> list[Path]:
    """Example documents that are skills or plans (other JSON files there are skipped)."""
    out = []
    for f in sorted(EXAMPLES.rglob("*.json")):
        kind = json.loads(f.read_text(encoding="utf-8")).get("kind")
        if kind in ("skill", "plan"):
            out.append(f)
    return out


@pytest.fixture
def store(tmp_path) -> Path:
    root = tmp_path / "memory"
    added = 0
    for f in skill_files():
        code, out, _ = run("memory", "add", str(f), "--memory", str(root), "-r", "ur10")
        if code == 0:
            added += out.count("added")
    assert added >= 3, "examples/skills should give at least three skills"
    return root


def test_add_list_show_search_rm(store):
    code, out, _ = run("memory", "list", "--memory", str(store), "--json")
    assert code == 0
    listing = json.loads(out)
    assert listing["memory"] == str(store) and listing["invalid"] == []
    ids = [r["id"] for r in listing["records"]]
    # -r names the embodiment of this execution; a skill that says where it was learned keeps
    # that embodiment too (the exported learned skills carry "rebel")
    assert len(ids) >= 3 and all("ur10" in r["embodiments"] for r in listing["records"])

    code, out, _ = run("memory", "list", "--memory", str(store))
    assert code == 0 and f"{len(ids)} records, 0 invalid" in out

    code, out, _ = run("memory", "show", ids[0], "--memory", str(store), "--json")
    assert code == 0 and json.loads(out)["id"] == ids[0]
    name = json.loads(out)["skill"]["name"]
    code, out, _ = run("memory", "show", ids[0][:-4], "--memory", str(store))  # a unique prefix
    assert code == 0 and name in out and "success" in out

    code, out, _ = run(
        "memory", "search", "put the cup into the basket", "--target", "cup",
        "--extents", "0.08,0.08,0.10", "-r", "ur10", "-k", "2", "--memory", str(store), "--json",
    )  # fmt: skip
    assert code == 0
    hits = json.loads(out)["hits"]
    assert len(hits) == 2 and hits[0]["score"] >= hits[1]["score"]
    assert {"id", "name", "score", "reason", "parts"} <= set(hits[0])
    code, out, _ = run("memory", "search", "pick up the cube", "--memory", str(store))
    assert code == 0 and "score" in out

    code, out, _ = run("memory", "rm", ids[0], "--memory", str(store))
    assert code == 0 and "removed" in out
    assert not (store / f"{ids[0]}.json").exists()
    code, out, _ = run("memory", "list", "--memory", str(store), "--json")
    assert ids[0] not in [r["id"] for r in json.loads(out)["records"]]


def test_adding_the_same_file_again_updates_statistics(store):
    f = skill_files()[0]
    code, out, _ = run("memory", "add", str(f), "--failure", "--memory", str(store))
    assert code == 0 and out.startswith("updated")
    records = SkillMemory(store).list().records
    assert max(r.stats.attempts for r in records) >= 2


def test_list_shows_invalid_documents_with_their_reason(store):
    (store / "broken-0123456789ab.json").write_text("{not json", encoding="utf-8")
    (store / "wrong-0123456789ab.json").write_text('{"kind": "skill_record"}', encoding="utf-8")
    code, out, _ = run("memory", "list", "--memory", str(store), "--json")
    assert code == 0
    invalid = {Path(e["path"]).name: e["reason"] for e in json.loads(out)["invalid"]}
    assert set(invalid) == {"broken-0123456789ab.json", "wrong-0123456789ab.json"}
    assert "required" in invalid["wrong-0123456789ab.json"].lower()
    code, out, _ = run("memory", "list", "--memory", str(store))
    assert code == 0 and out.count("invalid ") >= 2 and "broken-0123456789ab.json" in out
    assert (store / "broken-0123456789ab.json").exists()
    code, _, err = run("memory", "show", "broken-0123456789ab", "--memory", str(store))
    one_error_line(code, err, "broken-0123456789ab.json", "fix or remove")
    code, out, _ = run("memory", "rm", "broken-0123456789ab", "--memory", str(store))
    assert code == 0 and not (store / "broken-0123456789ab.json").exists()
    n = len(SkillMemory(store).list().records)
    one_error_line(*run("memory", "rm", "", "--memory", str(store))[::2], "no skill record")
    one_error_line(*run("memory", "rm", "p", "--memory", str(store))[::2], "no skill record")
    assert len(SkillMemory(store).list().records) == n


def test_export_then_import_into_another_store(store, tmp_path):
    archive = tmp_path / "library.zip"
    code, out, _ = run("memory", "export", str(archive), "--memory", str(store))
    assert code == 0 and "exported" in out and zipfile.is_zipfile(archive)
    other = tmp_path / "other"
    code, out, _ = run("memory", "import", str(archive), "--memory", str(other))
    n = len(SkillMemory(store).list().records)
    assert code == 0 and f"{n} added" in out
    code, out, _ = run("memory", "import", str(archive), "--memory", str(other))
    assert code == 0 and f"0 added, 0 updated, {n} unchanged" in out


def test_memory_comes_from_the_environment(store):
    code, out, _ = run("memory", "list", "--json", env={"MARS_MEMORY": str(store)})
    assert code == 0 and json.loads(out)["memory"] == str(store)


def test_search_with_a_scene_graph_node(store, tmp_path):
    node = ObjectNode(
        id="cup", label="cup", caption="blue cup (8x8x10 cm)", centroid_m=(0.0, 0.0, 0.45),
        extents_m=(0.08, 0.08, 0.1), yaw_rad=0.0, point_count=100, visible_fraction=1.0,
        last_seen_s=0.0, source="observed",
    )  # fmt: skip
    graph = tmp_path / "graph.json"
    graph.write_text(SceneGraph(time_s=0.0, nodes=(node,)).to_json(), encoding="utf-8")
    code, out, err = run(
        "memory", "search", "pick up the cup", "--graph", str(graph), "--target", "cup",
        "--memory", str(store), "--json",
    )  # fmt: skip
    assert code == 0, err
    assert "open top like it" in json.loads(out)["hits"][0]["reason"]
    code, _, err = run(
        "memory", "search", "x", "--graph", str(graph), "--target", "mug", "--memory", str(store)
    )
    one_error_line(code, err, "unknown scene-graph node 'mug'", "cup")


def test_empty_memory_search_and_list(tmp_path):
    code, out, _ = run("memory", "search", "open the drawer", "--memory", str(tmp_path), "--json")
    assert code == 0 and json.loads(out)["hits"] == []
    code, out, _ = run("memory", "list", "--memory", str(tmp_path / "new"))
    assert code == 0 and "0 records" in out


def test_bad_inputs_give_one_clear_line_and_exit_2(store, tmp_path):
    m = ("--memory", str(store))
    one_error_line(*run("memory", "show", "no_such_skill", *m)[::2], "no skill record")
    one_error_line(*run("memory", "rm", "../../etc/passwd", *m)[::2], "no skill record")
    one_error_line(*run("memory", "search", "x", "--extents", "1,2", *m)[::2], "--extents")
    one_error_line(*run("memory", "search", "x", "--target", "cup", "--top", "ajar", *m)[::2],
                   "--top", "open")  # fmt: skip
    one_error_line(*run("memory", "search", "x", "-k", "0", *m)[::2], "-k")
    one_error_line(*run("memory", "add", str(tmp_path / "missing.json"), *m)[::2], "cannot read")
    hostile = tmp_path / "hostile.zip"
    with zipfile.ZipFile(hostile, "w") as zf:
        zf.writestr("../../evil.json", "{}")
    before = sorted(p.name for p in store.iterdir())
    one_error_line(*run("memory", "import", str(hostile), *m)[::2], "nothing imported", "..")
    assert sorted(p.name for p in store.iterdir()) == before
    a_file = tmp_path / "file"
    a_file.write_text("x")
    one_error_line(*run("memory", "list", "--memory", str(a_file))[::2], "is a file")


def test_bench_memory_reports_accuracy_and_latency():
    code, out, err = run("bench", "memory", "--records", "300", "--json")
    assert code == 0, err
    result = json.loads(out)
    acc, lat = result["retrieval"], result["latency"]
    assert acc["skills"] >= 30 and acc["queries"] >= 20 and acc["top1_accuracy"] >= 0.9
    assert lat["records"] == 300 and lat["searches"] > 0
    assert {"median_ms", "p90_ms"} <= set(lat["warm_search"])
    assert lat["cold_index_build_s"] >= 0 and "without_object" in result["retrieval_ablations"]
