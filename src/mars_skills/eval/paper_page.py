"""`mars eval paper`'s tables as Markdown and as one self-contained HTML page with charts
(inline SVG, `report.plots`): our figures with their intervals beside the paper's, every
table and chart labelled with its agents and perception."""

from __future__ import annotations

import html
from typing import Any

from mars_skills.report.plots import PALETTE, Axis, Bars, Series, bar_chart, chart

CSS = """
body{font-family:system-ui,sans-serif;margin:2em;max-width:1300px;color:#222}
h1{font-size:1.4em} h2{font-size:1.15em;margin-top:2em;border-bottom:1px solid #ccc}
table{border-collapse:collapse;font-size:.9em} td,th{border:1px solid #ddd;padding:3px 6px}
th{background:#f4f4f4} td.paper{color:#666} .note{color:#555;font-size:.9em}
figure{margin:1em 0} figcaption{font-size:.85em;color:#555;max-width:900px}
"""


def _pct(v: float | None) -> str:
    """A rate as a percentage, with a decimal only where it has one (the paper's 70.5 %)."""
    if v is None:
        return "–"
    p = 100 * v
    return f"{p:.0f}%" if abs(p - round(p)) < 0.05 else f"{p:.1f}%"


def _rate(ours: dict[str, Any]) -> str:
    lo, hi = ours["S_R_ci"]
    count = f" ({ours['successes']}/{ours['trials']})" if "successes" in ours else ""
    return f"{_pct(ours['S_R'])} [{100 * lo:.0f}–{100 * hi:.0f}%]{count}"


def _mean(value: float, ci: list[float], digits: int = 2) -> str:
    return f"{value:.{digits}f} [{ci[0]:.{digits}f}–{ci[1]:.{digits}f}]"


def _num(v: float) -> str:
    return f"{v:g}"


def labels_line(result: dict[str, Any], table: dict[str, Any]) -> str:
    """Who produced the figures: our agents and perception, the paper's agents."""
    perception = (table.get("perception") or result.get("perception") or {}).get("label", "?")
    quick = " QUICK smoke run (not the paper's trial counts)." if result.get("quick") else ""
    return (
        f"Ours: agents {table.get('agents', result['agents'])}; perception {perception}; "
        f"MuJoCo. Paper: {result['paper_agents']}.{quick}"
    )


def _protocol_line(result: dict[str, Any], key: str) -> str:
    if key == "IV":
        t = result["tables"]["IV"]
        learning = t.get("learning") or {}
        learned = learning.get("learned")
        skills = (
            f" ({sum(map(bool, learned.values()))} of {len(learned)} tasks learned)"
            if isinstance(learned, dict) and learned
            else ""
        )
        return (
            f"The first {t['chains']} of CALVIN's 1000 chains of 5 tasks on the {t['robot']}, "
            f"each from a copy of the memory of one learning phase{skills}; intervals: Wilson "
            "95 % per position, seeded bootstrap 95 % over chains for the average length."
        )
    return (
        f"Each row: its trial count × seeds {result['seeds']}, each (row, variant, seed) from "
        "an empty memory. S_R pools every trial (Wilson 95 % interval, successes/trials); T_S "
        "is the mean over seeds (seeded bootstrap 95 % interval). T_S = T means never. Mean: "
        "over the rows, with a seeded bootstrap interval over the rows."
    )


# ------------------------------------------------------------------ markdown


def _md_rows_table(t: dict[str, Any]) -> list[str]:
    variants = t["variants"]
    head = ["Task", "Robot (ours / paper)", "Trials (ours / paper)", "Metric"]
    for label in variants.values():
        head += [f"{label} (ours)", f"{label} (paper)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in t["rows"]:
        cells = row["variants"]
        n = next(iter(cells.values()))["ours"]["trials"]
        t_s = [
            x
            for v in variants
            for x in (
                _mean(cells[v]["ours"]["T_S"], cells[v]["ours"]["T_S_ci"]),
                _num(cells[v]["paper"]["T_S"]),
            )
        ]
        s_r = [
            x for v in variants for x in (_rate(cells[v]["ours"]), _pct(cells[v]["paper"]["S_R"]))
        ]
        lines.append(
            f"| {row['task']} | {row['robot']} / {row['paper_robot']} | "
            f"{n} / {row['paper_trials']} | T_S | " + " | ".join(t_s) + " |"
        )
        lines.append("| | | | S_R | " + " | ".join(s_r) + " |")
    m = t["mean"]
    lines.append(
        "| Mean | | | T_S | "
        + " | ".join(
            x
            for v in variants
            for x in (
                _mean(m[v]["ours"]["T_S"], m[v]["ours"]["T_S_ci"]),
                _num(m[v]["paper"]["T_S"]),
            )
        )
        + " |"
    )
    lines.append(
        "| | | | S_R | "
        + " | ".join(x for v in variants for x in (_rate(m[v]["ours"]), _pct(m[v]["paper"]["S_R"])))
        + " |"
    )
    return lines


def _md_table_iv(t: dict[str, Any]) -> list[str]:
    lines = ["| Method | 1 | 2 | 3 | 4 | 5 | Avg. Len |", "|---|---|---|---|---|---|---|"]
    for v in t["variants"].values():
        ours, paper = v["ours"], v["paper"]
        by_pos = [
            f"{_pct(p)} [{100 * ci[0]:.0f}–{100 * ci[1]:.0f}%]"
            for p, ci in zip(
                ours["success_by_position"], ours["success_by_position_ci"], strict=True
            )
        ]
        lines.append(
            f"| {v['label']} (ours, {ours['chains']} chains) | "
            + " | ".join(by_pos)
            + f" | {_mean(ours['avg_len'], ours['avg_len_ci'])} |"
        )
        lines.append(
            f"| {v['label']} (paper, {paper['chains']} chains) | "
            + " | ".join(_pct(p) for p in paper["success_by_position"])
            + f" | {paper['avg_len']:g} |"
        )
    return lines


def to_markdown(result: dict[str, Any]) -> str:
    """The tables as Markdown, each with its labels and protocol line."""
    out = ["# MARS paper tables, regenerated", ""]
    for key, t in result["tables"].items():
        out += [f"## {t['title']}", "", labels_line(result, t), "", _protocol_line(result, key), ""]
        out += _md_table_iv(t) if key == "IV" else _md_rows_table(t)
        out.append("")
    out.append(f"Wall time: {result['wall_s']:.1f} s.")
    return "\n".join(out) + "\n"


# ------------------------------------------------------------------ HTML


def _html_table(md_lines: list[str]) -> str:
    """A Markdown table (as `_md_*` writes it) as an HTML table; paper columns greyed."""
    head = [c.strip() for c in md_lines[0].strip("|").split("|")]
    rows = ["<tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr>"]
    for line in md_lines[2:]:
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        rows.append(
            "<tr>"
            + "".join(
                f"<td{' class=paper' if '(paper' in head[i] or '(paper' in cells[0] else ''}>"
                f"{html.escape(c)}</td>"
                for i, c in enumerate(cells)
            )
            + "</tr>"
        )
    return "<table>" + "".join(rows) + "</table>"


def _figure(svg: str, caption: str) -> str:
    return f"<figure>{svg}<figcaption>{html.escape(caption)}</figcaption></figure>"


def _rows_charts(t: dict[str, Any], caption: str) -> list[str]:
    names = [r["task"] for r in t["rows"]] + ["Mean"]
    figures = []
    for metric, axis, scale in (
        ("S_R", Axis("S_R (success rate, %)", lo=0.0, hi=100.0), 100.0),
        ("T_S", Axis("T_S (trials to first success)", lo=0.0), 1.0),
    ):
        groups = []
        for i, (v, label) in enumerate(t["variants"].items()):
            colour = PALETTE[i % len(PALETTE)]
            ours = [r["variants"][v]["ours"] for r in t["rows"]] + [t["mean"][v]["ours"]]
            paper = [r["variants"][v]["paper"] for r in t["rows"]] + [t["mean"][v]["paper"]]
            groups.append(
                Bars(
                    f"{label} (ours)",
                    tuple(None if o[metric] is None else scale * o[metric] for o in ours),
                    lo=tuple(scale * o[f"{metric}_ci"][0] for o in ours),
                    hi=tuple(scale * o[f"{metric}_ci"][1] for o in ours),
                    colour=colour,
                )
            )
            groups.append(
                Bars(
                    f"{label} (paper)",
                    tuple(scale * p[metric] for p in paper),
                    colour=colour,
                    hatched=True,
                )
            )
        svg = bar_chart(
            names,
            groups,
            axis,
            f"{t['title'].split(':')[0]}: {metric}, ours vs paper",
            width=max(640.0, 110.0 * len(names)),
        )
        figures.append(_figure(svg, f"{metric}; whiskers: 95 % intervals. {caption}"))
    return figures


def _iv_chart(t: dict[str, Any], caption: str) -> str:
    series = []
    xs = (1.0, 2.0, 3.0, 4.0, 5.0)
    for i, v in enumerate(t["variants"].values()):
        colour = PALETTE[i % len(PALETTE)]
        ours = v["ours"]
        series.append(
            Series(
                f"{v['label']} (ours, {ours['chains']} chains)",
                xs,
                tuple(100 * p for p in ours["success_by_position"]),
                colour=colour,
                lo=tuple(100 * ci[0] for ci in ours["success_by_position_ci"]),
                hi=tuple(100 * ci[1] for ci in ours["success_by_position_ci"]),
            )
        )
        series.append(
            Series(
                f"{v['label']} (paper, {v['paper']['chains']} chains)",
                xs,
                tuple(100 * p for p in v["paper"]["success_by_position"]),
                kind="points",
                colour=colour,
            )
        )
    svg = chart(
        series,
        Axis("tasks completed in the chain (position)", lo=1.0, hi=5.0, integer=True),
        Axis("chains completed that far (%)", lo=0.0, hi=100.0),
        "Table IV: LH-MTLC success by chain position, ours vs paper",
        width=560,
        height=240,
    )
    return _figure(svg, f"Lines: ours with 95 % Wilson intervals; dots: the paper. {caption}")


def to_html(result: dict[str, Any]) -> str:
    """One self-contained page (no script, no external reference): per table its labels,
    the table and its charts."""
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'><title>MARS paper tables</title>"
        f"<style>{CSS}</style></head><body><h1>MARS paper tables, regenerated</h1>"
    ]
    if result.get("quick"):
        parts.append(
            "<p class='note'><b>QUICK smoke run</b>: 1 trial per row, seed 0, 2 chains — "
            "not the paper's trial counts.</p>"
        )
    for key, t in result["tables"].items():
        caption = labels_line(result, t)
        parts.append(f"<h2>{html.escape(t['title'])}</h2>")
        parts.append(f"<p class='note'>{html.escape(caption)}<br>")
        parts.append(f"{html.escape(_protocol_line(result, key))}</p>")
        if key == "IV":
            parts.append(_html_table(_md_table_iv(t)))
            parts.append(_iv_chart(t, caption))
        else:
            parts.append(_html_table(_md_rows_table(t)))
            parts += _rows_charts(t, caption)
    parts.append(f"<p class='note'>Wall time: {result['wall_s']:.1f} s.</p></body></html>")
    return "".join(parts)
