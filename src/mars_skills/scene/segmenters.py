"""The segmenter seam: an Observation in, per-camera object masks with labels out.

`SimSegmenter` reads the renderer's object-id buffer (the default in simulation: exact masks
and object names). `GeometricSegmenter` (in `geometric.py`) needs no learned model and no ids:
given the scene file it locates the fixture map and matches point clusters to the declared
objects (`map_matching.py`); without one, support-plane removal and clustering of the fused
point cloud with colour and shape words, what a user with a real RGB-D camera and no model of
the scene can run. A learned detector would be a third implementation. A segmenter with a
`reset()` method has it called by `Perception.reset` (a new episode).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal, Protocol

import numpy as np

from mars_skills.observation import Observation
from mars_skills.scene.lifting import LiftedPoints
from mars_skills.scene.relation import ROBOT_NODE

if TYPE_CHECKING:
    from mars_skills.scene.scene_map import SceneMap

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
    perception does not lift twice). An empty result says why in `reason`. `scene_map`: the
    scene map posed where the segmenter located the fixtures (None: the scene file's pose);
    `pixels_per_point`: how many image pixels each lifted point stands for (a segmenter that
    lifts every n-th pixel on both axes: n²); `depth_noise_m`: the depth scatter the segmenter
    measured (σ, m; 0: exact or unknown)."""

    masks: Mapping[str, np.ndarray]
    segments: Mapping[int, SegmentInfo]
    points: LiftedPoints | None = None
    reason: str = ""
    timings_ms: Mapping[str, float] = field(default_factory=dict)
    scene_map: SceneMap | None = None
    pixels_per_point: float = 1.0
    depth_noise_m: float = 0.0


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
                ids = np.where(_any_of(ids, robot_ids), np.int32(-1), ids)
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


def _any_of(ids: np.ndarray, values: list[int]) -> np.ndarray:
    """`np.isin(ids, values)`; for a few values (an arm is one or a few bodies) as
    comparisons, several times faster than isin's general path."""
    if len(values) > 8:
        return np.isin(ids, values)
    out = ids == values[0]
    for v in values[1:]:
        out |= ids == v
    return out


def make_segmenter(name: str, **kwargs: object) -> Segmenter:
    """`"sim"` or `"geometric"`; raises UnknownNameError naming the valid options. The
    geometric one takes `robot=`, `T_world_base=` and `scene=` (the SceneSpec whose objects
    it matches; without it, anonymous clusters); the sim one ignores them."""
    from mars_skills.errors import UnknownNameError

    if name == "sim":
        return SimSegmenter()
    if name == "geometric":
        from mars_skills.scene.geometric import GeometricSegmenter

        return GeometricSegmenter(**kwargs)  # type: ignore[arg-type]
    raise UnknownNameError("segmenter", name, SEGMENTERS)
