"""Stable node ids over time: detections matched to tracks, hidden tracks remembered briefly.

A detection that names its object (simulation ids) keeps that name as its id. An anonymous one
(geometric segmentation) is matched to the live track with the same label words nearest to it
(Hungarian assignment on centroid distance, gated at `gate_m`, a label mismatch costing
`label_cost_m`); unmatched detections start new tracks `<label>_<n>`. A track not seen in an
update stays in the graph as hidden for `max_hidden_s`, with its last geometry.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from mars_skills.scene.graph import ObjectNode


@dataclass(frozen=True)
class Detection:
    """One object seen now: `name` when the segmenter knows it, else None."""

    name: str | None
    label: str
    centroid_m: np.ndarray


@dataclass
class Track:
    id: str
    label: str
    centroid_m: np.ndarray
    last_seen_s: float
    node: ObjectNode | None = None


def _slug(label: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", label.lower()).strip("_") or "object"


class Tracker:
    """Keeps tracks between `assign` calls (the only state of perception besides config)."""

    def __init__(
        self, max_hidden_s: float = 2.0, gate_m: float = 0.15, label_cost_m: float = 0.05
    ) -> None:
        self.max_hidden_s = max_hidden_s
        self.gate_m = gate_m
        self.label_cost_m = label_cost_m
        self.tracks: dict[str, Track] = {}
        self._counter: dict[str, int] = {}

    def reset(self) -> None:
        self.tracks.clear()
        self._counter.clear()

    def _new_id(self, label: str) -> str:
        slug = _slug(label)
        while True:
            n = self._counter.get(slug, 0) + 1
            self._counter[slug] = n
            candidate = f"{slug}_{n}"
            if candidate not in self.tracks:
                return candidate

    def assign(self, time_s: float, detections: Sequence[Detection]) -> list[str]:
        """Ids for `detections` (same order); updates the tracks' positions and times."""
        ids: list[str | None] = [None] * len(detections)
        taken: set[str] = set()
        for i, d in enumerate(detections):
            if d.name is not None:
                ids[i] = d.name
                taken.add(d.name)
        anon = [i for i, d in enumerate(detections) if d.name is None]
        free = [t for t in self.tracks.values() if t.id not in taken]
        if anon and free:
            cost = np.empty((len(anon), len(free)))
            for r, i in enumerate(anon):
                for c, t in enumerate(free):
                    dist = float(np.linalg.norm(detections[i].centroid_m - t.centroid_m))
                    cost[r, c] = dist + (
                        0.0 if t.label == detections[i].label else self.label_cost_m
                    )
            rows, cols = linear_sum_assignment(cost)
            for r, c in zip(rows, cols, strict=True):
                if cost[r, c] <= self.gate_m:
                    ids[anon[r]] = free[c].id
        out: list[str] = []
        for i, d in enumerate(detections):
            tid = ids[i] or self._new_id(d.label)
            track = self.tracks.get(tid)
            if track is None:
                self.tracks[tid] = Track(tid, d.label, d.centroid_m.copy(), time_s)
            else:
                track.label, track.centroid_m, track.last_seen_s = d.label, d.centroid_m, time_s
            out.append(tid)
        return out

    def remember(self, node: ObjectNode) -> None:
        """Store the node last built for a track (what a hidden track shows)."""
        if node.id in self.tracks:
            self.tracks[node.id].node = node

    def hidden(self, time_s: float, seen: set[str]) -> list[ObjectNode]:
        """Last nodes of tracks not in `seen` and seen within `max_hidden_s`; drops older ones
        (and any track that moved backwards in time, e.g. after a reset)."""
        out = []
        for tid in list(self.tracks):
            if tid in seen:
                continue
            t = self.tracks[tid]
            age = time_s - t.last_seen_s
            if age > self.max_hidden_s or age < 0 or t.node is None:
                del self.tracks[tid]
                continue
            out.append(t.node.model_copy(update={"visible_fraction": 0.0}))
        return out
