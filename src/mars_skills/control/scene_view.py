"""The executor's view of a scene graph: object boxes, grasp poses and relations.

The executor needs only this much of a scene graph; `from_graph` in `mars_skills.scene` makes
one from a perceived graph. Keeping it small lets a real robot's perception plug in unchanged.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from mars_skills.scene.relation import Relation

if TYPE_CHECKING:
    from mars_skills.scene.graph import SceneGraph


@dataclass(frozen=True)
class Box:
    """An upright box: centroid_m (3,), extents_m (3,) full sizes, yaw_rad about world z."""

    centroid_m: np.ndarray
    extents_m: np.ndarray
    yaw_rad: float = 0.0


@dataclass(frozen=True)
class SceneView:
    """boxes by node id; grasps[(node id, candidate name)] = T_world_grasp (4, 4), grasp frame
    z = approach into the object, y = finger closing axis; relations that hold."""

    boxes: Mapping[str, Box]
    relations: frozenset[Relation]
    grasps: Mapping[tuple[str, str], np.ndarray] = field(default_factory=dict)
    time_s: float = 0.0


def view_of(graph: SceneGraph) -> SceneView:
    """The executor's view of a scene graph (boxes, grasp candidates, relations)."""
    boxes = {
        n.id: Box(np.asarray(n.centroid_m, float), np.asarray(n.extents_m, float), n.yaw_rad)
        for n in graph.nodes
    }
    grasps: dict[tuple[str, str], np.ndarray] = {
        (n.id, str(g.name)): g.T_world_grasp for n in graph.nodes for g in n.grasps
    }
    return SceneView(
        boxes=boxes, relations=frozenset(graph.relations), grasps=grasps, time_s=graph.time_s
    )
