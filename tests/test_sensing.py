"""Every figure records its perception, users choose it everywhere, bad names get one line; the
executor's telemetry times each termination check."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from mars_skills.errors import UnknownNameError
from mars_skills.sensing import Sensing, noise_names

ROOT = Path(__file__).resolve().parents[1]
MARS = str(Path(sys.executable).parent / "mars")


def _mars(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [MARS, *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=600,
    )


def test_sensing_names_and_label() -> None:
    assert {"none", "realsense"} <= set(noise_names())
    s = Sensing("geometric", "realsense")
    assert s.label == "geometric segmenter, realsense noise"
    assert Sensing(noise="none").label == "sim segmenter, no noise"
    assert Sensing().label == "sim segmenter, the scene file's sensor noise"
    assert Sensing(graph="truth").as_dict()["label"].endswith("TRUTH graph (debug)")
    with pytest.raises(UnknownNameError, match="valid: none, realsense"):
        Sensing(noise="foggy")
    with pytest.raises(UnknownNameError, match="geometric"):
        Sensing(segmenter="oracle")  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "args",
    [
        ("run", "lift the cube", "--noise", "foggy"),
        ("skill", "run", "examples/skills/tabletop/pick_cube.json", "--noise", "foggy"),
        ("eval", "table2", "--noise", "foggy", "--trials", "1"),
        ("eval", "novel", "--noise", "foggy", "--trials", "1"),
        ("bench", "skills", "--noise", "foggy", "--trials", "1"),
        ("run", "lift the cube", "--segmenter", "oracle"),
    ],
)
def test_an_unknown_perception_choice_is_one_line(args: tuple[str, ...], tmp_path: Path) -> None:
    r = _mars(*args)
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), r.stderr
    assert ("realsense" in lines[0]) or ("geometric" in lines[0])
    assert "Traceback" not in r.stderr


def test_skill_run_and_mars_run_record_their_perception(tmp_path: Path) -> None:
    r = _mars(
        "skill",
        "run",
        "examples/skills/calvin_articulated/press_button_led_on.json",
        "--scene",
        "calvin",
        "--noise",
        "realsense",
        "--json",
    )
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["perception"] == {
        "segmenter": "sim",
        "noise": "realsense",
        "graph": "perception",
        "label": "sim segmenter, realsense noise",
    }
    checks = [
        c for rep in doc["reports"] for c in (rep["telemetry"] or {}).get("termination_checks", [])
    ]
    assert checks, "the press has a termination rule: its checks are timed"
    assert all(c["latency_ms"] > 0 for c in checks)
    times = [c["time_s"] for c in checks]
    assert times == sorted(times)

    out = tmp_path / "trace"
    r = _mars(
        "run",
        "lift the cube",
        "--trials",
        "1",
        "--max-skills",
        "1",
        "--no-memory",
        "--noise",
        "realsense",
        "--out",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    assert "perception: sim segmenter, realsense noise" in r.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["perception"]["noise"] == "realsense"
    assert summary["perception"]["segmenter"] == "sim"
