"""Small inline SVG charts for the reports: line, step, point and bar series on numeric axes,
and grouped bars over categories, each with axes, ticks, axis titles (units in them) and a
legend.

The output is a bare `<svg>` element (no XML declaration, no namespace URL, no script) meant to
be pasted into an HTML page that opens from disk. No plotting library: pygal, the maintained
pure-Python option, links a tooltip script from a CDN by default, and an optional extra would
still need a fallback of our own, so the reports draw with these ~250 lines instead.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from html import escape
from typing import Literal

SeriesKind = Literal["line", "step", "points", "bars"]

PALETTE = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#7f7f7f")

_MARGIN_LEFT, _MARGIN_RIGHT, _MARGIN_TOP, _MARGIN_BOTTOM = 58.0, 12.0, 30.0, 44.0
_LEGEND_ROW = 14.0


@dataclass(frozen=True)
class Series:
    """One data series. `kind`: `line` joins the points, `step` holds each value until the next
    x (a state such as gripper closed), `points` marks each point, `bars` draws a bar from 0.
    `lo`/`hi` (same length as `y`, optional) draw an interval whisker at each point."""

    label: str
    x: tuple[float, ...]
    y: tuple[float, ...]
    kind: SeriesKind = "line"
    colour: str | None = None
    lo: tuple[float, ...] | None = None
    hi: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if len(self.x) != len(self.y):
            raise ValueError(f"series {self.label!r}: {len(self.x)} x values, {len(self.y)} y")
        for name, bound in (("lo", self.lo), ("hi", self.hi)):
            if bound is not None and len(bound) != len(self.y):
                raise ValueError(f"series {self.label!r}: {name} has {len(bound)} values")


@dataclass(frozen=True)
class Axis:
    """An axis: its title (with the unit, e.g. "sim time (s)") and optional fixed range;
    `integer` keeps ticks on whole numbers (trial, step)."""

    title: str
    lo: float | None = None
    hi: float | None = None
    integer: bool = False


@dataclass(frozen=True)
class Bars:
    """One group member of a grouped bar chart: a value per category, optional interval."""

    label: str
    values: tuple[float | None, ...]
    lo: tuple[float, ...] | None = None
    hi: tuple[float, ...] | None = None
    colour: str | None = None
    hatched: bool = False  # drawn lighter with an outline: a reference (the paper's figure)


def nice_ticks(lo: float, hi: float, count: int = 5, integer: bool = False) -> list[float]:
    """Round tick values covering [lo, hi] with a 1-2-5 step, about `count` of them."""
    if not math.isfinite(lo) or not math.isfinite(hi):
        return [0.0]
    if hi <= lo:
        hi = lo + (1.0 if lo == 0 else abs(lo) * 0.1)
    raw = (hi - lo) / max(count, 1)
    mag = 10 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw)
    if integer:
        step = max(1.0, math.ceil(step))
    first = math.ceil(lo / step - 1e-9) * step
    ticks = []
    t = first
    while t <= hi + step * 1e-9:
        ticks.append(round(t, 10))
        t += step
    return ticks


def _fmt(v: float) -> str:
    if v == int(v) and abs(v) < 1e6:
        return str(int(v))
    return f"{v:.3g}"


def _range(values: Sequence[float], axis: Axis, zero: bool) -> tuple[float, float]:
    finite = [v for v in values if math.isfinite(v)]
    lo = axis.lo if axis.lo is not None else min(finite, default=0.0)
    hi = axis.hi if axis.hi is not None else max(finite, default=1.0)
    if zero and axis.lo is None:
        lo = min(lo, 0.0)
    if hi <= lo:
        hi = lo + 1.0
    if axis.hi is None:  # up to the next tick, so the top of the data has a labelled line
        ticks = nice_ticks(lo, hi, 4, axis.integer)
        step = ticks[1] - ticks[0] if len(ticks) > 1 else 1.0
        hi = math.ceil(hi / step - 1e-9) * step
    return lo, hi


class _Frame:
    """The plot area of a chart and its data-to-pixel maps."""

    def __init__(
        self,
        width: float,
        height: float,
        legend_rows: int,
        x: tuple[float, float],
        y: tuple[float, float],
    ) -> None:
        self.left, self.right = _MARGIN_LEFT, width - _MARGIN_RIGHT
        self.top = _MARGIN_TOP + legend_rows * _LEGEND_ROW
        self.bottom = height - _MARGIN_BOTTOM
        self.x0, self.x1 = x
        self.y0, self.y1 = y

    def px(self, x: float) -> float:
        return self.left + (x - self.x0) / (self.x1 - self.x0) * (self.right - self.left)

    def py(self, y: float) -> float:
        y = min(max(y, self.y0), self.y1)
        return self.bottom - (y - self.y0) / (self.y1 - self.y0) * (self.bottom - self.top)


def _open(width: float, height: float, title: str) -> list[str]:
    return [
        f'<svg class="chart" width="{width:g}" height="{height:g}" '
        f'viewBox="0 0 {width:g} {height:g}" role="img" font-family="sans-serif" font-size="11">',
        f"<title>{escape(title)}</title>",
        f'<text x="{width / 2:g}" y="14" text-anchor="middle" font-size="12" '
        f'font-weight="bold">{escape(title)}</text>',
    ]


def _legend_layout(labels: Sequence[str], width: float) -> list[tuple[float, int]]:
    """(x, row) of each legend entry, flowed left to right and wrapped at the chart's width
    (text width estimated at 6.5 px per character)."""
    out, x, row = [], _MARGIN_LEFT, 0
    for label in labels:
        w = 14 + 6.5 * len(label) + 14
        if x + w > width and x > _MARGIN_LEFT:
            x, row = _MARGIN_LEFT, row + 1
        out.append((x, row))
        x += w
    return out


def _legend(labels: Sequence[tuple[str, str, bool]], width: float) -> list[str]:
    """Legend entries (label, colour, hatched) in flowed rows under the title."""
    out = []
    layout = _legend_layout([label for label, _, _ in labels], width)
    for (label, colour, hatched), (x, row) in zip(labels, layout, strict=True):
        y = _MARGIN_TOP + row * _LEGEND_ROW
        out.append(
            f'<rect class="legend" x="{x:.1f}" y="{y - 8:.1f}" width="10" height="10" '
            f'{_fill(colour, hatched)}/><text x="{x + 14:.1f}" y="{y:.1f}">'
            f"{escape(label)}</text>"
        )
    return out


def _fill(colour: str, hatched: bool) -> str:
    if hatched:
        return f'fill="{colour}" fill-opacity="0.25" stroke="{colour}"'
    return f'fill="{colour}"'


def _legend_rows(labels: Sequence[str], width: float, show: bool) -> int:
    return 1 + max(row for _, row in _legend_layout(labels, width)) if show and labels else 0


def _y_axis(f: _Frame, axis: Axis) -> list[str]:
    out = [
        f'<line class="axis" x1="{f.left:g}" y1="{f.top:g}" x2="{f.left:g}" y2="{f.bottom:g}" '
        'stroke="#333"/>'
    ]
    for t in nice_ticks(f.y0, f.y1, 4, axis.integer):
        if f.y0 - 1e-9 <= t <= f.y1 + 1e-9:
            y = f.py(t)
            out.append(
                f'<line class="tick" x1="{f.left - 4:g}" y1="{y:.1f}" x2="{f.right:g}" '
                f'y2="{y:.1f}" stroke="#ddd"/><text x="{f.left - 6:g}" y="{y + 4:.1f}" '
                f'text-anchor="end">{_fmt(t)}</text>'
            )
    mid = (f.top + f.bottom) / 2
    out.append(
        f'<text class="axis-title" x="12" y="{mid:.1f}" text-anchor="middle" '
        f'transform="rotate(-90 12 {mid:.1f})">{escape(axis.title)}</text>'
    )
    return out


def _x_title(f: _Frame, title: str, height: float) -> str:
    return (
        f'<text class="axis-title" x="{(f.left + f.right) / 2:.1f}" y="{height - 6:g}" '
        f'text-anchor="middle">{escape(title)}</text>'
    )


def _whisker(x: float, y_lo: float, y_hi: float, colour: str) -> str:
    return (
        f'<path class="interval" d="M{x - 3:.1f},{y_lo:.1f}H{x + 3:.1f}M{x:.1f},{y_lo:.1f}'
        f'V{y_hi:.1f}M{x - 3:.1f},{y_hi:.1f}H{x + 3:.1f}" stroke="{colour}" fill="none"/>'
    )


def chart(
    series: Sequence[Series],
    x: Axis,
    y: Axis,
    title: str,
    width: float = 460,
    height: float = 200,
    legend: bool | None = None,
) -> str:
    """An SVG chart of `series` on numeric axes; `legend` None shows one for two or more
    series. Each line/step series is one `<polyline>` with one vertex per data point (a step
    series two per point after the first), each point of a `points` series one `<circle>`,
    each bar one `<rect class="bar">`."""
    colours = [s.colour or PALETTE[i % len(PALETTE)] for i, s in enumerate(series)]
    xs = [v for s in series for v in s.x]
    ys = [v for s in series for v in (*s.y, *(s.lo or ()), *(s.hi or ()))]
    bars = any(s.kind == "bars" for s in series)
    x_lo, x_hi = _range(xs, x, zero=False)
    if bars and x.lo is None:  # room for the first and last bar
        x_lo, x_hi = x_lo - 0.5, x_hi + 0.5
    show = len(series) > 1 if legend is None else legend
    legend_rows = _legend_rows([s.label for s in series], width, show)
    height += legend_rows * _LEGEND_ROW
    f = _Frame(width, height, legend_rows, (x_lo, x_hi), _range(ys, y, zero=True))
    out = _open(width, height, title)
    if legend_rows:
        out += _legend([(s.label, c, False) for s, c in zip(series, colours, strict=True)], width)
    out += _y_axis(f, y)
    out.append(
        f'<line class="axis" x1="{f.left:g}" y1="{f.bottom:g}" x2="{f.right:g}" '
        f'y2="{f.bottom:g}" stroke="#333"/>'
    )
    for t in nice_ticks(x_lo, x_hi, 6, x.integer):
        if x_lo - 1e-9 <= t <= x_hi + 1e-9:
            out.append(
                f'<text x="{f.px(t):.1f}" y="{f.bottom + 14:g}" text-anchor="middle">'
                f"{_fmt(t)}</text>"
            )
    out.append(_x_title(f, x.title, height))
    n_bars = sum(s.kind == "bars" for s in series)
    slot = min((f.px(x_lo + 1) - f.px(x_lo)) * 0.8, 48.0 * n_bars) / max(n_bars, 1) if bars else 0.0
    bar_index = 0
    for s, colour in zip(series, colours, strict=True):
        label = escape(s.label)
        pts = [(f.px(a), f.py(b)) for a, b in zip(s.x, s.y, strict=True)]
        if s.kind == "line" or s.kind == "step":
            if s.kind == "step":
                pts = _step(pts)
            coords = " ".join(f"{a:.1f},{b:.1f}" for a, b in pts)
            out.append(
                f'<polyline class="series" data-label="{label}" points="{coords}" '
                f'fill="none" stroke="{colour}" stroke-width="1.8"/>'
            )
        elif s.kind == "points":
            out += [
                f'<circle class="point" data-label="{label}" cx="{a:.1f}" cy="{b:.1f}" r="3" '
                f'fill="{colour}"/>'
                for a, b in pts
            ]
        else:
            offset = (bar_index - (n_bars - 1) / 2) * slot
            bar_index += 1
            for a, b in pts:
                top, base = min(b, f.py(0.0)), max(b, f.py(0.0))
                out.append(
                    f'<rect class="bar" data-label="{label}" x="{a + offset - slot / 2:.1f}" '
                    f'y="{top:.1f}" width="{slot:.1f}" height="{base - top:.1f}" '
                    f'fill="{colour}"/>'
                )
        if s.lo is not None and s.hi is not None:
            shift = (bar_index - 1 - (n_bars - 1) / 2) * slot if s.kind == "bars" else 0.0
            for a, lo, hi in zip(s.x, s.lo, s.hi, strict=True):
                tint = "#333" if s.kind == "bars" else colour
                out.append(_whisker(f.px(a) + shift, f.py(lo), f.py(hi), tint))
    out.append("</svg>")
    return "".join(out)


def _step(pts: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """A step path: each value held until the next point's x."""
    out: list[tuple[float, float]] = []
    for i, p in enumerate(pts):
        if i:
            out.append((p[0], pts[i - 1][1]))
        out.append(p)
    return out


def bar_chart(
    categories: Sequence[str],
    groups: Sequence[Bars],
    y: Axis,
    title: str,
    width: float = 640,
    height: float = 240,
) -> str:
    """Grouped bars: one group per category, one bar per `Bars` member (a missing value draws
    no bar), an interval whisker where `lo`/`hi` are given. Category names under the axis."""
    colours = [g.colour or PALETTE[i % len(PALETTE)] for i, g in enumerate(groups)]
    values = [v for g in groups for v in (*g.values, *(g.lo or ()), *(g.hi or ())) if v is not None]
    legend_rows = _legend_rows([g.label for g in groups], width, len(groups) > 1)
    height += 14 + legend_rows * _LEGEND_ROW  # room for two lines of category names
    y_range = _range(values, y, zero=True)
    f = _Frame(width, height, legend_rows, (0.0, float(len(categories))), y_range)
    out = _open(width, height, title)
    if legend_rows:
        out += _legend(
            [(g.label, c, g.hatched) for g, c in zip(groups, colours, strict=True)], width
        )
    out += _y_axis(f, y)
    out.append(
        f'<line class="axis" x1="{f.left:g}" y1="{f.bottom:g}" x2="{f.right:g}" '
        f'y2="{f.bottom:g}" stroke="#333"/>'
    )
    slot = (f.px(1.0) - f.px(0.0)) * 0.8 / max(len(groups), 1)
    for c, name in enumerate(categories):
        centre = f.px(c + 0.5)
        words = name.split()
        lines = [" ".join(words[: (len(words) + 1) // 2]), " ".join(words[(len(words) + 1) // 2 :])]
        for k, line in enumerate(t for t in lines if t):
            out.append(
                f'<text class="category" x="{centre:.1f}" y="{f.bottom + 13 + 11 * k:g}" '
                f'text-anchor="middle" font-size="9">{escape(line)}</text>'
            )
        for g_i, (g, colour) in enumerate(zip(groups, colours, strict=True)):
            v = g.values[c]
            if v is None:
                continue
            x = centre + (g_i - (len(groups) - 1) / 2) * slot
            top, base = min(f.py(v), f.py(0.0)), max(f.py(v), f.py(0.0))
            style = _fill(colour, g.hatched)
            out.append(
                f'<rect class="bar" data-label="{escape(g.label)}" x="{x - slot / 2:.1f}" '
                f'y="{top:.1f}" width="{slot * 0.92:.1f}" height="{base - top:.1f}" {style}>'
                f"<title>{escape(g.label)}: {_fmt(v)}</title></rect>"
            )
            if g.lo is not None and g.hi is not None:
                out.append(_whisker(x, f.py(g.lo[c]), f.py(g.hi[c]), "#333"))
    out.append("</svg>")
    return "".join(out)
