"""Colour words and colour modes of point sets, from RGB under unknown shading.

Hue is what shading leaves alone, so colours are compared by hue (degrees); pixels with low
saturation (< 0.2) or value (< 0.12) are achromatic (white, grey, black).
"""

from __future__ import annotations

import numpy as np

ACHROMATIC_S = 0.2
HUELESS_S = 0.04
HIGHLIGHT_V = 0.9
DARK_V = 0.12
MODE_SHARE = 0.15
MODE_SEPARATION_DEG = 40.0
SAME_HUE_DEG = 30.0
_NAMES = (
    (15.0, "red"),
    (40.0, "orange"),
    (70.0, "yellow"),
    (170.0, "green"),
    (200.0, "cyan"),
    (260.0, "blue"),
    (290.0, "purple"),
    (345.0, "pink"),
    (360.0, "red"),
)


def hsv(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hue (deg, 0 … 360), saturation and value (0 … 1) of uint8 colours (N, 3)."""
    c = np.asarray(rgb, dtype=float).T / 255.0  # (3, N): contiguous channels
    r, g, b = c[0], c[1], c[2]
    mx = np.maximum(np.maximum(r, g), b)  # max and min are exact: the axis-1 reductions' numbers
    mn = np.minimum(np.minimum(r, g), b)
    delta = mx - mn
    chromatic = delta > 1e-9
    safe = np.where(chromatic, delta, 1.0)
    h = np.where(
        mx == r,
        ((g - b) / safe) % 6.0,
        np.where(mx == g, (b - r) / safe + 2.0, (r - g) / safe + 4.0),
    )
    h = np.where(chromatic, 60.0 * h, 0.0)
    lit = mx > 1e-9
    s = np.where(lit, delta / np.where(lit, mx, 1.0), 0.0)
    return h, s, mx


def _hue_dist(a: np.ndarray | float, b: np.ndarray | float) -> np.ndarray:
    d = np.abs(np.asarray(a) - np.asarray(b)) % 360.0
    return np.asarray(np.minimum(d, 360.0 - d))


def _modes(
    h: np.ndarray, chroma: np.ndarray, n: int, min_count: int | None = None
) -> tuple[list[float], bool]:
    """Hue modes (deg) holding ≥ 15 % of the n points (or ≥ `min_count` points), and
    whether an achromatic one does."""
    need = MODE_SHARE * n if min_count is None else min(MODE_SHARE * n, min_count)
    hist, _ = np.histogram(h[chroma], bins=36, range=(0.0, 360.0))
    smooth = hist + 0.5 * (np.roll(hist, 1) + np.roll(hist, -1))
    peaks = [
        i for i in range(36) if smooth[i] >= smooth[i - 1] and smooth[i] > smooth[(i + 1) % 36]
    ]
    modes: list[float] = []
    for i in sorted(peaks, key=lambda i: -smooth[i]):
        centre = 10.0 * i + 5.0
        count = (_hue_dist(h[chroma], centre) <= SAME_HUE_DEG).sum()
        if count >= need and all(_hue_dist(centre, m) > MODE_SEPARATION_DEG for m in modes):
            modes.append(centre)
    return modes, bool((~chroma).sum() >= need)


def split_by_color(
    h: np.ndarray, s: np.ndarray, v: np.ndarray, min_count: int | None = None
) -> np.ndarray:
    """(N,) colour-mode label of each point (0 = the largest mode); a mode needs 15 % of the
    points or `min_count` of them (a small cube against a big basket)."""
    n = len(h)
    if n == 0:
        return np.zeros(0, dtype=int)
    chroma = (s >= ACHROMATIC_S) & (v >= DARK_V)
    modes, grey = _modes(h, chroma, n, min_count)
    if len(modes) + int(grey) <= 1:
        return np.zeros(n, dtype=int)
    label = np.zeros(n, dtype=int)
    if modes:
        d = np.stack([_hue_dist(h, m) for m in modes], axis=1)
        label = d.argmin(axis=1)
    if grey:
        grey_label = len(modes)
        label = np.where(~chroma, grey_label, label)
    counts = np.bincount(label)
    order = np.argsort(-counts)
    return np.asarray(np.argsort(order)[label])


def color_word(h: np.ndarray, s: np.ndarray, v: np.ndarray, hue_only: bool = False) -> str:
    """One colour word for a point set: its dominant hue's name ("red", "blue", … "brown"
    for dark orange/red) or white/grey/black when mostly achromatic. `hue_only` skips the
    brown/dark distinction (for comparing parts of one object under different light)."""
    if len(h) == 0:
        return ""
    chroma = (s >= ACHROMATIC_S) & (v >= DARK_V)
    if chroma.sum() < 0.5 * len(h):
        if hue_only:
            return "grey"
        val = float(np.median(v))
        return "white" if val > 0.8 else "black" if val < 0.2 else "grey"
    modes, _ = _modes(h, chroma, int(chroma.sum()))
    hue = modes[0] if modes else float(np.median(h[chroma]))
    name = next(word for limit, word in _NAMES if hue < limit)
    if not hue_only and name in ("orange", "red") and float(np.median(v[chroma])) < 0.6:
        return "brown"
    return name


def dominant_hue(h: np.ndarray, s: np.ndarray, v: np.ndarray) -> float | None:
    """Hue (deg) of the largest colour mode, None when the points are mostly achromatic."""
    chroma = (s >= ACHROMATIC_S) & (v >= DARK_V)
    if chroma.sum() < 0.5 * len(h):
        return None
    modes, _ = _modes(h, chroma, int(chroma.sum()))
    return modes[0] if modes else float(np.median(h[chroma]))


def support_colored(
    h: np.ndarray, s: np.ndarray, v: np.ndarray, hue: float | None, on_plane: bool
) -> np.ndarray:
    """(N,) bool: points coloured like a surface of hue `hue` (None: achromatic).

    Hue is trusted down to saturation 0.04 (a highlight on a tan table stays warm, a grey
    pedestal is bluish). Below that a point has no hue: on the plane it counts only if at
    least as bright as the surface's median and 0.9 (a highlight, not a grey object); off the
    plane (shaded edges and legs) it counts, as do dark points."""
    weak = s < HUELESS_S
    dark = v < DARK_V
    if hue is None:
        return np.asarray((s < ACHROMATIC_S) | dark)
    like = ~weak & ~dark & (_hue_dist(h, hue) <= SAME_HUE_DEG)
    if on_plane:
        bright = v >= max(HIGHLIGHT_V, float(np.median(v[like])) if like.any() else 1.0)
        return np.asarray(like | (weak & bright))
    return np.asarray(like | weak | dark)
