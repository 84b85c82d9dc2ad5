"""Simulator ground truth at one instant — for task oracles and scoring only.

No agent, executor or termination check may read a `WorldSnapshot`: they see what a real robot
sees (images, depth, the perceived scene graph, proprioception). Oracles compare two snapshots,
`start` (when a task began) and `now`, the way CALVIN's task checker compares two info dicts.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

ROBOT = "robot"  # every robot geom counts as this one object in contacts


@dataclass(frozen=True)
class ObjectState:
    """Pose, velocity and world axis-aligned bounds of one scene object.

    pos_m (3,), quat_wxyz (4,), linvel_m_s (3,), angvel_rad_s (3,) in the world frame;
    aabb_min_m / aabb_max_m (3,): bounds of the object's collision geoms in the world frame.
    """

    pos_m: np.ndarray
    quat_wxyz: np.ndarray
    linvel_m_s: np.ndarray
    angvel_rad_s: np.ndarray
    aabb_min_m: np.ndarray
    aabb_max_m: np.ndarray


@dataclass(frozen=True)
class WorldSnapshot:
    """Everything an oracle may look at.

    objects: every scene object by name. joints: displacement of each jointed object (metres for
    slides, radians for hinges). indicators: light states. contacts: unordered pairs of object
    names in contact (robot geoms all count as "robot"). roots: object -> its top ancestor (the
    desk for a drawer), i.e. CALVIN's "body" when a rule says "touches exactly one body".
    """

    time_s: float
    objects: Mapping[str, ObjectState]
    joints: Mapping[str, float]
    indicators: Mapping[str, bool]
    contacts: frozenset[frozenset[str]]
    roots: Mapping[str, str]

    def touching(self, name: str) -> set[str]:
        """Names of the objects (or "robot") in contact with `name`."""
        return {other for pair in self.contacts if name in pair for other in pair - {name}}

    def bodies_touching(self, name: str) -> set[str]:
        """Like `touching`, but each object replaced by its top ancestor (CALVIN bodies)."""
        return {self.roots.get(o, o) for o in self.touching(name)}
