"""The two agents' seams: what a planner and a monitor see, and what they answer.

Everything an agent decides is data: a `Skill` or a `Stop` from the planner, a `Verdict` from
the monitor (outcome, feedback, refined skill, reset, remember), so a run can be traced and
replayed. Both may be rule-based (offline) or backed by a language model.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np
from pydantic import BaseModel, ConfigDict

from mars_skills.control.report import ExecutionReport
from mars_skills.scene.graph import GraphDiff, SceneGraph
from mars_skills.skill import Skill


class Stop(BaseModel):
    """The planner's stop token ∅: the task is done, or cannot be done (then `failed`)."""

    model_config = ConfigDict(frozen=True)
    kind: Literal["stop"] = "stop"
    reason: str
    failed: bool = False


class Verdict(BaseModel):
    """(o, f, σ̃, r, m) of the paper: outcome, feedback, refined skill, reset, remember."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    kind: Literal["verdict"] = "verdict"
    outcome: Literal["success", "failure"]
    feedback: str
    refined: Skill | None = None
    reset: bool = False
    remember: bool = False
    task_complete: bool = False


@dataclass(frozen=True)
class HistoryEntry:
    """One executed skill and what the monitor said about it (the interaction history h_t)."""

    skill: Skill
    status: str
    outcome: str
    feedback: str
    refined: Skill | None = None


@dataclass(frozen=True)
class Retrieved:
    """A skill from memory with its retrieval score and reason."""

    skill: Skill
    score: float
    reason: str
    record_id: str
    target_extents_m: tuple[float, float, float] | None = None  # of the object it was learned on


@dataclass(frozen=True)
class PlannerContext:
    """I, x_t, S_t, the controller library, retrieved skills and h_t."""

    instruction: str
    graph: SceneGraph
    image_rgb: np.ndarray | None
    robot: str
    gripper: str
    retrieved: Sequence[Retrieved] = ()
    history: Sequence[HistoryEntry] = ()
    controller_library: str = ""
    first_graph: SceneGraph | None = None  # S_0 of this trial (for progress checks)


@dataclass(frozen=True)
class MonitorContext:
    """I, x_t, S_t, σ_t, x_{t+1}, S_{t+1}, the graph diff and the execution report."""

    instruction: str
    skill: Skill
    report: ExecutionReport
    graph_before: SceneGraph
    graph_after: SceneGraph
    diff: GraphDiff
    image_before: np.ndarray | None
    image_after: np.ndarray | None
    robot: str
    gripper: str
    attempt: int = 0  # skills executed so far in this trial
    history: Sequence[HistoryEntry] = field(default_factory=tuple)
    # False when this run allows no reset (an LH-MTLC chain's subtask): asking for one
    # ends the attempt, so a monitor keeps refining instead
    reset_allowed: bool = True
    # False when the skill started where the last one ended, not at home: its failure may lie
    # in the path from there, and the next attempt starts from home (the loop moves it there)
    started_at_home: bool = True


class Planner(Protocol):
    def propose(self, ctx: PlannerContext) -> Skill | Stop: ...


class Monitor(Protocol):
    def evaluate(self, ctx: MonitorContext) -> Verdict: ...
