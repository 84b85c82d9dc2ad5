"""Task oracles: what "done" means for each task of the shipped scenes, from ground truth."""

from mars_skills.sim.tasks.calvin import CALVIN_TASKS
from mars_skills.sim.tasks.registry import TASKS, get_task, tasks_for
from mars_skills.sim.tasks.tabletop import TABLETOP_TASKS
from mars_skills.sim.tasks.task import Oracle, Task

__all__ = ["CALVIN_TASKS", "TABLETOP_TASKS", "TASKS", "Oracle", "Task", "get_task", "tasks_for"]
