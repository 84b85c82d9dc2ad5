"""`mars report`: the SVG chart module, the page of a real trace (trials table, charts,
before/after images, nothing external) and the Rerun recording."""

from __future__ import annotations

import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from mars_skills.cli import main
from mars_skills.report.plots import Axis, Bars, Series, bar_chart, chart, nice_ticks


def _svg(text: str) -> ET.Element:
    root = ET.fromstring(text)
    assert root.tag == "svg"
    return root


def _vertices(polyline: ET.Element) -> list[tuple[float, float]]:
    return [tuple(map(float, p.split(","))) for p in polyline.attrib["points"].split()]  # type: ignore[misc]


def test_nice_ticks_are_round_and_cover_the_range() -> None:
    assert nice_ticks(0.0, 1.0, 5) == [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
    assert nice_ticks(0.0, 7.0, 6, integer=True) == [0.0, 2.0, 4.0, 6.0]
    assert nice_ticks(3.0, 3.0) and all(t == round(t, 10) for t in nice_ticks(0.013, 0.91))


def test_each_series_kind_draws_one_mark_per_point() -> None:
    xs, ys = (0.0, 1.0, 2.0, 3.0), (1.0, 2.0, 0.0, 3.0)
    svg = chart(
        [
            Series("line", xs, ys),
            Series("state", xs, (0.0, 1.0, 1.0, 0.0), kind="step"),
            Series("checks", xs[:3], (1.0, 0.0, 1.0), kind="points"),
            Series("bars", xs, ys, kind="bars", lo=(0.5,) * 4, hi=(3.5,) * 4),
        ],
        Axis("sim time (s)"),
        Axis("force (N)"),
        "a <chart> & more",
    )
    root = _svg(svg)
    lines = {p.attrib["data-label"]: _vertices(p) for p in root.iter("polyline")}
    assert len(lines["line"]) == 4
    assert len(lines["state"]) == 2 * 4 - 1  # a step holds each value to the next x
    assert len([c for c in root.iter("circle") if c.attrib["data-label"] == "checks"]) == 3
    assert len([r for r in root.iter("rect") if r.attrib.get("class") == "bar"]) == 4
    assert len([p for p in root.iter("path") if p.attrib.get("class") == "interval"]) == 4
    texts = [t.text for t in root.iter("text")]
    assert "sim time (s)" in texts and "force (N)" in texts and "a <chart> & more" in texts
    # larger values are higher on the page (smaller y), inside the plot area
    ys_px = [y for _, y in lines["line"]]
    assert ys_px[3] < ys_px[1] < ys_px[0] < ys_px[2]


def test_grouped_bars_skip_missing_values_and_draw_intervals() -> None:
    svg = bar_chart(
        ["Open Drawer", "Pick and Place Cup", "Mean"],
        [
            Bars("MARS (ours)", (0.8, None, 0.5), lo=(0.5, 0.0, 0.3), hi=(0.9, 0.0, 0.7)),
            Bars("MARS (paper)", (0.8, 0.86, 0.77), hatched=True),
        ],
        Axis("S_R (%)", lo=0.0, hi=1.0),
        "Table II",
    )
    root = _svg(svg)
    assert len([r for r in root.iter("rect") if r.attrib.get("class") == "bar"]) == 5
    assert len([p for p in root.iter("path") if p.attrib.get("class") == "interval"]) == 2
    assert {"Open", "Drawer", "Mean"} <= {t.text for t in root.iter("text")}


@pytest.fixture(scope="module")
def trace(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real two-trial run of the paper's cup task (UR10, offline agents)."""
    out = tmp_path_factory.mktemp("report") / "cup"
    args = ["run", "put the cup into the basket", "--scene", "tabletop", "--robot", "ur10"]
    args += ["--task", "cup_in_basket", "--trials", "2", "--no-memory", "--out", str(out)]
    with pytest.raises(SystemExit) as done:
        main([*args, "--json"])
    assert done.value.code == 0
    return out


def _mars(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as done:
        main(list(args))
    captured = capsys.readouterr()
    return int(done.value.code or 0), captured.out, captured.err


def test_report_of_a_real_trace_has_the_table_charts_and_labelled_images(
    trace: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _, err = _mars(capsys, "report", str(trace))
    assert code == 0, err
    page = (trace / "report.html").read_text(encoding="utf-8")
    assert "http" not in page  # nothing external: no CDN, no namespace URL, no script
    assert "<script" not in page
    table = re.search(r"<table class='trials'>(.*?)</table>", page)
    assert table is not None
    for header in ("trial", "seed", "success", "skills", "resets", "stop reason", "wall time"):
        assert f"<th>{header}" in table.group(1)
    assert table.group(1).count("<tr>") == 1 + 2  # header + one row per trial
    svgs = [_svg(s) for s in re.findall(r"<svg.*?</svg>", page, re.S)]
    titles = [s.findtext("title") or "" for s in svgs]
    assert "Success over trials" in titles
    success = svgs[titles.index("Success over trials")]
    assert len([r for r in success.iter("rect") if r.attrib.get("class") == "bar"]) == 2
    assert any("peak TCP speed" in t for t in titles)
    assert any("peak contact force" in t for t in titles)
    assert any("gripper and termination checks" in t for t in titles)
    speed = [svg for svg, t in zip(svgs, titles, strict=True) if t.endswith(": TCP speed")]
    assert speed and any(len(line.attrib.get("points", "").split()) > 10 for line in
                         speed[0].iter("polyline"))  # fmt: skip  # a time series, not a peak
    assert any(t.endswith(": contact force") for t in titles)
    assert page.count("<figcaption>before the skill</figcaption>") >= 2
    assert page.count("<figcaption>after the skill</figcaption>") >= 2


def test_report_writes_a_rerun_recording_with_the_trace_entities(
    trace: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("rerun")
    from rerun.chunk import RrdReader

    rrd = tmp_path / "cup.rrd"
    code, out, err = _mars(capsys, "report", str(trace), "--rerun", str(rrd))
    assert code == 0, err
    assert rrd.is_file() and rrd.stat().st_size > 0 and str(rrd) in out
    schema = str(RrdReader(rrd).store().schema())
    for entity in ("/camera/before", "/camera/after", "/world/objects", "/world/relations"):
        assert entity in schema
    for entity in ("/world/tcp_path", "/telemetry/peak_contact_force_n", "/log/events"):
        assert entity in schema
    for timeline in ("trial", "step", "sim_time"):
        assert timeline in schema


def test_rerun_without_the_sdk_is_one_line_with_the_install_command(
    trace: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "rerun", None)  # `import rerun` raises ImportError
    code, _, err = _mars(capsys, "report", str(trace), "--rerun", str(tmp_path / "x.rrd"))
    assert code == 2
    assert len(err.strip().splitlines()) == 1
    assert "install with: pip install 'mars-skills[rerun]'" in err
    assert not (tmp_path / "x.rrd").exists()
