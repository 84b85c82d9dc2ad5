"""Which tasks each shipped scene has: look-up by scene name and task name."""

from __future__ import annotations

from mars_skills.errors import UnknownNameError
from mars_skills.sim.tasks.calvin import CALVIN_TASKS
from mars_skills.sim.tasks.tabletop import TABLETOP_TASKS
from mars_skills.sim.tasks.task import Task

TASKS: dict[str, dict[str, Task]] = {
    "calvin": {t.name: t for t in CALVIN_TASKS},
    "tabletop": {t.name: t for t in TABLETOP_TASKS},
}
"""Scene name -> task name -> task. Scenes not listed (a user's own file) have no tasks."""


def tasks_for(scene_name: str) -> list[Task]:
    """The tasks of a scene, sorted by name; [] for a scene without tasks."""
    tasks = TASKS.get(scene_name, {})
    return [tasks[name] for name in sorted(tasks)]


def get_task(scene_name: str, task_name: str) -> Task:
    """The task `task_name` of `scene_name`; raises UnknownNameError listing the valid ones."""
    tasks = TASKS.get(scene_name, {})
    try:
        return tasks[task_name]
    except KeyError:
        raise UnknownNameError("task", task_name, tasks) from None
