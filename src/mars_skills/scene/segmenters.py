"""The segmenter seam: an Observation in, per-camera object masks with labels out.

`SimSegmenter` reads the renderer's object-id buffer (the default in simulation: exact masks
and object names). `GeometricSegmenter` (in `geometric.py`) needs no learned model and no ids:
support-plane removal and clustering of the fused point cloud, what a user with a real RGB-D
camera and no detector can run. A learned detector would be a third implementation.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np

from mars_skills.observation import Observation
from mars_skills.scene.lifting import LiftedPoints
from mars_skills.scene.relation import ROBOT_NODE

SegmenterName = Literal["sim", "geometric"]
SEGMENTERS: tuple[SegmenterName, ...] = ("sim", "geometric")


@dataclass(frozen=True)
class SegmentInfo:
    """One segment (one object across all cameras): `key` its id in the masks, `label` class
    words ("block", "red box"), `object_name` the scene object it is when the segmenter knows
    (simulation ids), `support` True for a support surface found by plane fitting."""

    key: int
    label: str
    object_name: str | None = None
    support: bool = False


@dataclass(frozen=True)
class Segmentation:
    """masks: camera name -> (H, W) int32 segment keys (-1 = no object); segments by key.
    `points`: the fused, labelled points when the segmenter lifted them already (so
    perception does not lift twice). An empty result says why in `reason`."""

    masks: Mapping[str, np.ndarray]
    segments: Mapping[int, SegmentInfo]
    points: LiftedPoints | None = None
    reason: str = ""
    timings_ms: Mapping[str, float] = field(default_factory=dict)


class Segmenter(Protocol):
    """Anything that turns an observation into labelled masks."""

    name: str

    def segment(self, obs: Observation) -> Segmentation: ...


class SimSegmenter:
    """Masks from the simulator's segmentation buffer; the arm's own pixels are dropped.

    Frames without a segmentation buffer (a real camera) are skipped; if none has one the
    result is empty with a reason naming the fix.
    """

    name = "sim"

    def segment(self, obs: Observation) -> Segmentation:
        robot_ids = [i for i, n in obs.labels.items() if n == ROBOT_NODE]
        masks: dict[str, np.ndarray] = {}
        for name, frame in obs.frames.items():
            seg = frame.segmentation
            if seg is None or seg.size == 0:
                continue
            ids = np.asarray(seg, dtype=np.int32)
            if robot_ids:
                ids = np.where(np.isin(ids, robot_ids), np.int32(-1), ids)
            masks[name] = ids
        if not masks:
            return Segmentation(
                {}, {}, reason="no frame has a segmentation buffer; use --segmenter geometric"
            )
        segments = {
            int(i): SegmentInfo(key=int(i), label=n, object_name=n)
            for i, n in obs.labels.items()
            if n != ROBOT_NODE
        }
        return Segmentation(masks, segments)


def make_segmenter(name: str, **kwargs: object) -> Segmenter:
    """`"sim"` or `"geometric"`; raises UnknownNameError naming the valid options."""
    from mars_skills.errors import UnknownNameError

    if name == "sim":
        return SimSegmenter()
    if name == "geometric":
        from mars_skills.scene.geometric import GeometricSegmenter

        return GeometricSegmenter(**kwargs)  # type: ignore[arg-type]
    raise UnknownNameError("segmenter", name, SEGMENTERS)
