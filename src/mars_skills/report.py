"""`mars report DIR`: one self-contained HTML page of a run (no network; opens from disk).

Per trial a timeline of steps: the proposed skill (JSON, folded), the execution report, the
monitor's verdict, memory writes and resets, with the before/after images side by side (inlined
as data URLs); the run's summary at the top.
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path
from typing import Any

from mars_skills.errors import MarsError
from mars_skills.trace import read_events

_CSS = """
body{font-family:system-ui,sans-serif;margin:2em;max-width:1200px;color:#222}
h1{font-size:1.4em} h2{font-size:1.15em;margin-top:2em;border-bottom:1px solid #ccc}
table{border-collapse:collapse} td,th{border:1px solid #ddd;padding:4px 8px;text-align:left}
.step{border-left:4px solid #999;padding:.5em 1em;margin:1em 0;background:#fafafa}
.success{border-color:#2a2} .failure{border-color:#c33} .imgs img{width:320px;margin-right:8px}
pre{background:#f0f0f0;padding:.5em;overflow-x:auto;font-size:.85em} .muted{color:#777}
.error{border:2px solid #c33;padding:.5em 1em;background:#fee}
"""


def _img(root: Path, rel: str | None) -> str:
    if not rel or not (root / rel).exists():
        return ""
    data = base64.b64encode((root / rel).read_bytes()).decode()
    return f'<img src="data:image/png;base64,{data}" alt="{html.escape(rel)}">'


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


def render(root: Path) -> str:
    """The HTML of the run folder `root`."""
    if not (root / "events.jsonl").exists():
        raise MarsError(f"{root}: no events.jsonl; pass a folder written by `mars run --out`")
    events = read_events(root)
    summary: dict[str, Any] = {}
    if (root / "summary.json").exists():
        try:
            summary = json.loads((root / "summary.json").read_text(encoding="utf-8"))
        except json.JSONDecodeError as bad:
            where = root / "summary.json"
            raise MarsError(f"{where}: not JSON ({bad.msg}); the trace is damaged") from None
        if not isinstance(summary, dict):
            raise MarsError(f"{root / 'summary.json'}: not a run summary (a JSON object)")
    parts = [
        f"<!doctype html><html><head><meta charset='utf-8'><title>MARS run "
        f"{html.escape(str(summary.get('instruction', root.name)))}</title>"
        f"<style>{_CSS}</style></head><body>"
    ]
    parts.append(f"<h1>MARS run: {html.escape(str(summary.get('instruction', '')))}</h1>")
    error = summary.get("error") or next(
        (e.get("reason") for e in events if e["kind"] == "run_error"), None
    )
    if error:
        parts.append(f"<p class='error'>The run ended early: {html.escape(str(error))}</p>")
    if not summary:
        parts.append(
            "<p class='error'>No summary.json: the run did not finish writing its trace.</p>"
        )
    else:
        rows = "".join(
            f"<tr><th>{html.escape(k)}</th><td>{html.escape(_shown(k, v, summary))}</td></tr>"
            for k, v in summary.items()
            if k != "per_trial"
        )
        parts.append(f"<table>{rows}</table>")
    by_trial: dict[int, list[dict[str, Any]]] = {}
    for e in events:
        by_trial.setdefault(int(e["trial"]), []).append(e)
    for trial, evs in sorted(by_trial.items()):
        oracle = next((e for e in evs if e["kind"] == "oracle"), None)
        verdict = (
            " — unscored"
            if oracle is None
            else (" — oracle: success" if oracle["success"] else " — oracle: failure")
        )
        parts.append(f"<h2>Trial {trial}{verdict}</h2>")
        steps: dict[int, dict[str, Any]] = {}
        for e in evs:
            steps.setdefault(int(e["step"]), {}).setdefault(e["kind"], []).append(e)
        for step, kinds in sorted(steps.items()):
            prop = kinds.get("proposal", [{}])[0].get("proposal")
            if prop is None:
                continue
            ver = kinds.get("verdict", [{}])[0].get("verdict") or {}
            rep = kinds.get("execution", [{}])[0].get("report") or {}
            cls = ver.get("outcome", "")
            parts.append(f"<div class='step {cls}'><b>step {step}</b> ")
            if prop.get("kind") == "stop":
                parts.append(f"planner stops: {html.escape(prop.get('reason', ''))}</div>")
                continue
            parts.append(
                f"<b>{html.escape(prop.get('name', ''))}</b> on "
                f"{html.escape(prop.get('target_object', ''))} — executor: "
                f"{html.escape(rep.get('status', ''))} "
                f"<span class='muted'>({html.escape(rep.get('reason', ''))})</span>"
                f"<br>monitor: <b>{html.escape(cls)}</b> — "
                f"{html.escape(ver.get('feedback', ''))}"
            )
            if ver.get("refined"):
                parts.append(f"<br>refined: {html.escape(ver['refined'].get('name', ''))}")
            for w in kinds.get("memory_write", []):
                parts.append(
                    f"<br>memory: {'stored' if w.get('created') else 'updated'} "
                    f"{html.escape(str(w.get('record')))}"
                )
            for r in kinds.get("reset", []):
                parts.append(f"<br>reset: {html.escape(str(r.get('reason', '')))}")
            parts.append(
                "<div class='imgs'>"
                + _img(root, f"trial_{trial}/step_{step}_before.png")
                + _img(root, f"trial_{trial}/step_{step}_after.png")
                + "</div>"
            )
            parts.append(f"<details><summary>skill JSON</summary>{_pre(prop)}</details>")
            parts.append(f"<details><summary>execution report</summary>{_pre(rep)}</details>")
            parts.append("</div>")
    parts.append("</body></html>")
    return "".join(parts)


def write_report(root: Path, out: Path | None = None) -> Path:
    """Write `report.html` into the run folder (or to `out`); returns its path."""
    path = out or root / "report.html"
    path.write_text(render(root), encoding="utf-8")
    return path
