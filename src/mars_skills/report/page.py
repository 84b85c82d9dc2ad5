"""`mars report DIR`: one self-contained HTML page of a run (no network; opens from disk).

At the top the run's summary, a table of its trials (seed, success, skills, resets, stop
reason, wall time) and a chart of success over trials. Per trial the peak TCP speed and contact
force of each skill, then a timeline of steps: the proposed skill (JSON, folded), the execution
report, the monitor's verdict, memory writes and resets, the images before and after the skill
(inlined as data URLs) and a chart of its gripper state and termination checks over sim time.
Charts are inline SVG (`report.plots`).
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path
from typing import Any

from mars_skills.report.run_charts import peak_charts, success_chart, timeline_charts
from mars_skills.report.run_trace import RunTrace, StepTrace, TrialTrace, load_run

CSS = """
body{font-family:system-ui,sans-serif;margin:2em;max-width:1200px;color:#222}
h1{font-size:1.4em} h2{font-size:1.15em;margin-top:2em;border-bottom:1px solid #ccc}
table{border-collapse:collapse} td,th{border:1px solid #ddd;padding:4px 8px;text-align:left}
.step{border-left:4px solid #999;padding:.5em 1em;margin:1em 0;background:#fafafa}
.success{border-color:#2a2} .failure{border-color:#c33}
.imgs figure{display:inline-block;margin:0 8px 0 0} .imgs img{width:320px}
figcaption{font-size:.85em;color:#555} .charts svg{margin:4px 12px 4px 0;background:#fff}
pre{background:#f0f0f0;padding:.5em;overflow-x:auto;font-size:.85em} .muted{color:#777}
.error{border:2px solid #c33;padding:.5em 1em;background:#fee}
"""


def _e(value: Any) -> str:
    return html.escape(str(value))


def _img(root: Path, rel: str, label: str) -> str:
    """A figure with the image inlined and `label` ("before"/"after") as its caption."""
    if not (root / rel).exists():
        return ""
    data = base64.b64encode((root / rel).read_bytes()).decode()
    return (
        f"<figure><img src='data:image/png;base64,{data}' alt='{label}: {_e(rel)}'>"
        f"<figcaption>{label} the skill</figcaption></figure>"
    )


def _pre(obj: Any) -> str:
    return f"<pre>{html.escape(json.dumps(obj, indent=1))}</pre>"


def _shown(key: str, value: Any, summary: dict[str, Any]) -> str:
    """A summary value as the page shows it: no number where nothing was measured."""
    if key == "perception" and isinstance(value, dict):
        return str(value.get("label", value))
    if value is None and key in ("S_R", "T_S"):
        return "unscored (the run had no task)"
    if value is None and key == "monitor_accuracy":
        if summary.get("scored") is False:
            return "unscored (the run had no task)"
        return "none (no monitor verdict: the run had no monitor)"
    return str(value)


def _seconds(value: Any) -> str:
    return "" if value is None else f"{float(value):.2f}"


def _trials_table(summary: dict[str, Any]) -> str:
    """The per-trial table of `summary.json`'s `per_trial` (empty string without one)."""
    rows = summary.get("per_trial") or []
    if not rows:
        return ""
    shown = {None: "unscored", True: "yes", False: "no"}
    head = "".join(
        f"<th>{h}</th>"
        for h in ("trial", "seed", "success", "skills", "resets", "stop reason", "wall time (s)")
    )
    body = "".join(
        f"<tr><td>{_e(r.get('trial'))}</td><td>{_e(r.get('seed'))}</td>"
        f"<td>{shown.get(r.get('success'), _e(r.get('success')))}</td>"
        f"<td>{_e(r.get('skills'))}</td><td>{_e(r.get('resets', ''))}</td>"
        f"<td>{_e(r.get('stop', ''))}</td>"
        f"<td>{_seconds(r.get('wall_s'))}</td></tr>"
        for r in rows
    )
    return f"<h2>Trials</h2><table class='trials'><tr>{head}</tr>{body}</table>"


def _step(run: RunTrace, step: StepTrace) -> str:
    prop, rep, ver = step.proposal, step.report, step.verdict
    cls = ver.get("outcome", "")
    if step.is_stop:
        return (
            f"<div class='step {_e(cls)}'><b>step {step.step}</b> "
            f"planner stops: {_e(prop.get('reason', ''))}</div>"
        )
    parts = [
        f"<div class='step {_e(cls)}'><b>step {step.step}</b> ",
        f"<b>{_e(prop.get('name', ''))}</b> on {_e(prop.get('target_object', ''))} — executor: "
        f"{_e(rep.get('status', ''))} <span class='muted'>({_e(rep.get('reason', ''))})</span>"
        f"<br>monitor: <b>{_e(cls)}</b> — {_e(ver.get('feedback', ''))}",
    ]
    if ver.get("refined"):
        parts.append(f"<br>refined: {_e(ver['refined'].get('name', ''))}")
    for w in step.memory_writes:
        parts.append(
            f"<br>memory: {'stored' if w.get('created') else 'updated'} {_e(w.get('record'))}"
        )
    for r in step.resets:
        parts.append(f"<br>reset: {_e(r.get('reason', ''))}")
    parts.append(
        "<div class='imgs'>"
        + _img(run.root, step.file("before"), "before")
        + _img(run.root, step.file("after"), "after")
        + "</div>"
    )
    charts = timeline_charts(step)
    if charts:
        parts.append(f"<div class='charts'>{''.join(charts)}</div>")
    parts.append(f"<details><summary>skill JSON</summary>{_pre(prop)}</details>")
    parts.append(f"<details><summary>execution report</summary>{_pre(rep)}</details>")
    parts.append("</div>")
    return "".join(parts)


def _trial(run: RunTrace, trial: TrialTrace) -> str:
    verdict = {None: " — unscored", True: " — oracle: success", False: " — oracle: failure"}
    parts = [f"<h2>Trial {trial.trial}{verdict[trial.success]}</h2>"]
    peaks = peak_charts(trial)
    if peaks:
        parts.append(f"<div class='charts'>{''.join(peaks)}</div>")
    parts += [_step(run, s) for s in trial.steps]
    return "".join(parts)


def render(root: Path) -> str:
    """The HTML of the run folder `root`; MarsError for a folder without a readable trace."""
    run = load_run(root)
    summary = run.summary
    instruction = _e(summary.get("instruction", root.name))
    parts = [
        f"<!doctype html><html><head><meta charset='utf-8'><title>MARS run {instruction}"
        f"</title><style>{CSS}</style></head><body>",
        f"<h1>MARS run: {_e(summary.get('instruction', ''))}</h1>",
    ]
    if run.error:
        parts.append(f"<p class='error'>The run ended early: {_e(run.error)}</p>")
    if not summary:
        parts.append(
            "<p class='error'>No summary.json: the run did not finish writing its trace.</p>"
        )
    else:
        rows = "".join(
            f"<tr><th>{_e(k)}</th><td>{_e(_shown(k, v, summary))}</td></tr>"
            for k, v in summary.items()
            if k != "per_trial"
        )
        parts.append(f"<table>{rows}</table>")
        parts.append(_trials_table(summary))
    success = success_chart(run.trials)
    parts.append(
        f"<div class='charts'>{success}</div>"
        if success
        else "<p class='muted'>Success over trials: unscored (the run had no task).</p>"
    )
    parts += [_trial(run, t) for t in run.trials]
    parts.append("</body></html>")
    return "".join(parts)


def write_report(root: Path, out: Path | None = None) -> Path:
    """Write `report.html` into the run folder (or to `out`); returns its path."""
    path = out or root / "report.html"
    path.write_text(render(root), encoding="utf-8")
    return path
