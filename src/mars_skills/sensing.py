"""What perception runs on: the segmenter, the sensor-noise preset and the graph's source.

Every figure is only as good as its perception, so each one carries a `Sensing` record:
`summary.json` of `mars run`, the JSON of every `mars eval` and `mars bench`, the run report.
`sim` is the renderer's object ids (exact masks and names: no real camera gives them),
`geometric` needs none (planes, clusters and colour, matched against the scene file's object
declarations). `noise` names a sensor preset (`sim/noise.py`): `none` is a perfect camera;
None leaves the choice to the scene file's `[sensors]` table (none when it has none). A
session's own record (`SimSession.sensing`) always names the preset it runs with.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from typing import Any, Literal

from mars_skills.errors import UnknownNameError
from mars_skills.scene.segmenters import SEGMENTERS, SegmenterName

GraphSource = Literal["perception", "truth"]
GRAPH_SOURCES: tuple[GraphSource, ...] = ("perception", "truth")


def noise_names() -> tuple[str, ...]:
    """The sensor-noise presets a user may name (`sim/noise.py`)."""
    from mars_skills.sim.noise import NOISE_PRESETS

    return tuple(NOISE_PRESETS)


@dataclass(frozen=True)
class Sensing:
    """segmenter: `sim` | `geometric`; noise: a preset of `noise_names()` or None (the scene
    file's); graph: `perception` (what the agents see) or `truth` (simulator ground truth,
    debugging only). UnknownNameError names the valid options."""

    segmenter: SegmenterName = "sim"
    noise: str | None = None
    graph: GraphSource = "perception"

    def __post_init__(self) -> None:
        if self.segmenter not in SEGMENTERS:
            raise UnknownNameError("segmenter", self.segmenter, SEGMENTERS)
        if self.graph not in GRAPH_SOURCES:
            raise UnknownNameError("graph source", self.graph, GRAPH_SOURCES)
        if self.noise is not None and self.noise not in noise_names():
            raise UnknownNameError("noise preset", self.noise, noise_names())

    @property
    def label(self) -> str:
        """One line for tables and reports: "geometric segmenter, realsense noise"."""
        noise = {None: "the scene file's sensor noise", "none": "no noise"}.get(
            self.noise, f"{self.noise} noise"
        )
        graph = "" if self.graph == "perception" else ", TRUTH graph (debug)"
        return f"{self.segmenter} segmenter, {noise}{graph}"

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "label": self.label}

    def session_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of `SimSession` for this choice."""
        return {"segmenter": self.segmenter, "noise": self.noise, "graph": self.graph}


def perceived_with(records: list[dict[str, Any]], asked: Sensing) -> dict[str, Any]:
    """The one perception record of many runs (each session's own, with a scene file's
    noise resolved), or what was asked for when they differ or there are none."""
    seen = {json.dumps(r, sort_keys=True) for r in records}
    return dict(json.loads(seen.pop())) if len(seen) == 1 else asked.as_dict()
