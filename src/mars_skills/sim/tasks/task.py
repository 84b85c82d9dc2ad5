"""A task: a name, a description, and an oracle over (start, now) ground-truth snapshots."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from mars_skills.sim.snapshot import WorldSnapshot

Oracle = Callable[[WorldSnapshot, WorldSnapshot], bool]


@dataclass(frozen=True)
class Task:
    """One scoreable task of a scene.

    `success(start, now)` is True once the task is done, judged from simulator ground truth.
    `tags` group tasks (CALVIN's category number as "calvin_cat:N", a family such as "drawer").
    """

    name: str
    scene: str
    description: str
    oracle: Oracle = field(repr=False)
    tags: tuple[str, ...] = ()

    def success(self, start: WorldSnapshot, now: WorldSnapshot) -> bool:
        return bool(self.oracle(start, now))
