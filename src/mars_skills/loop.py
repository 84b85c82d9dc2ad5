"""Algorithm 1 of the paper: the MARS skill acquisition and execution loop, over trials.

A trial is one episode from a freshly reset, seeded scene with a budget of `max_skills` skill
executions. Per step: the planner proposes a skill or stops; the shield and executor run it;
perception observes; the monitor returns (outcome, feedback, refined skill, reset, remember);
memory and history are updated; the scene is reset when the monitor asks. The task oracle
scores each trial after it ends — it is never shown to an agent. Memory persists across trials
(and runs, when a directory is given); the interaction history does not.

Metrics (README, "Trials and metrics"): S_R = successful trials / trials; T_S = index of the
first successful trial (0 = the first trial succeeded, T = never); monitor accuracy = share of
the monitor's verdicts whose judgement "the task is complete" (or not) agreed with the oracle
at that moment. A run without a task is unscored: S_R, T_S, each trial's success and the
monitor accuracy are None; a run without a monitor has no monitor accuracy.

A write that fails mid-run (the memory's or the trace's folder became read-only, a full disk)
ends the run cleanly: the trial in progress is recorded as unfinished, `RunResult.error` holds
the reason, and the trace's last event says it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mars_skills.agents.protocol import (
    HistoryEntry,
    Monitor,
    MonitorContext,
    Planner,
    PlannerContext,
    Retrieved,
    Stop,
    Verdict,
)
from mars_skills.backends.protocol import Backend
from mars_skills.control.report import step_succeeded
from mars_skills.errors import LinkLost
from mars_skills.memory import ObjectDescriptor, SkillMemory
from mars_skills.memory.record import record_id
from mars_skills.scene.graph import SceneGraph, diff
from mars_skills.sim.tasks.task import Task
from mars_skills.skill import Skill
from mars_skills.trace import Trace


@dataclass(frozen=True)
class LoopConfig:
    trials: int = 10
    max_skills: int = 8
    seed: int = 0
    retrieve_k: int = 5
    reset: bool = True  # False: each trial starts from the scene as the last one left it
    # (an LH-MTLC chain's subtasks) with the arm first moved home from wherever the last one
    # left it (holding what it holds); a monitor's reset request then ends the trial instead
    images: bool = True  # False: no camera picture for the agents or the trace (rule-based
    # agents read only the scene graph; a picture costs a render pass)


@dataclass
class TrialResult:
    trial: int
    seed: int
    success: bool | None  # None: unscored (no task)
    skills_executed: int
    judged_done: bool | None = None  # the monitor's last word: is the task complete?
    stop_reason: str = ""
    wall_s: float = 0.0
    resets: int = 0


@dataclass
class RunResult:
    instruction: str
    scene: str
    robot: str
    task: str | None
    trials: list[TrialResult]
    model_calls: int = 0
    tokens: int = 0
    cost_usd: float = 0.0
    # per monitor verdict: (the monitor said the task is complete, the oracle said so then)
    judgements: list[tuple[bool, bool]] = field(default_factory=list)
    error: str | None = None  # why the run ended early (a failed write), else None
    perception: dict[str, Any] = field(default_factory=dict)  # `Sensing.as_dict()` of the session

    @property
    def scored(self) -> bool:
        return self.task is not None

    @property
    def finished(self) -> list[TrialResult]:
        """The scored trials (a trial cut short by a failed write is not scored)."""
        return [t for t in self.trials if t.success is not None]

    @property
    def success_rate(self) -> float | None:
        done = self.finished
        return sum(bool(t.success) for t in done) / len(done) if done else None

    @property
    def trials_to_success(self) -> int | None:
        done = self.finished
        if not done:
            return None
        return next((i for i, t in enumerate(done) if t.success), len(done))

    @property
    def monitor_accuracy(self) -> float | None:
        """Share of monitor verdicts that agreed with the oracle; None if none was scored."""
        if not self.judgements:
            return None
        return sum(said == truth for said, truth in self.judgements) / len(self.judgements)

    def summary(self) -> dict[str, Any]:
        return {
            "instruction": self.instruction,
            "scene": self.scene,
            "robot": self.robot,
            "task": self.task,
            "perception": self.perception,
            "scored": self.scored,
            "trials": len(self.trials),
            "S_R": self.success_rate,
            "T_S": self.trials_to_success,
            "skills_executed": sum(t.skills_executed for t in self.trials),
            "monitor_accuracy": self.monitor_accuracy,
            "monitor_verdicts_scored": len(self.judgements),
            "error": self.error,
            "wall_s": round(sum(t.wall_s for t in self.trials), 3),
            "model_calls": self.model_calls,
            "tokens": self.tokens,
            "estimated_cost_usd": round(self.cost_usd, 4),
            "per_trial": [
                {
                    "trial": t.trial,
                    "seed": t.seed,
                    "success": t.success,
                    "skills": t.skills_executed,
                    "resets": t.resets,
                    "stop": t.stop_reason,
                    "wall_s": round(t.wall_s, 3),
                }
                for t in self.trials
            ],
        }


def _retrieve(
    memory: SkillMemory | None, instruction: str, graph: SceneGraph, robot: str, k: int
) -> list[Retrieved]:
    if memory is None:
        return []
    from mars_skills.agents.intent import GroundingError, ground

    target = None
    try:
        node = graph.node(ground(instruction, graph).target)
        target = ObjectDescriptor.from_node(node) if node is not None else None
    except GroundingError:
        pass
    hits = memory.search(instruction, target=target, embodiment=robot, k=k)
    return [
        Retrieved(
            h.record.skill,
            h.score,
            h.reason,
            h.record.id,
            h.record.target.extents_m if h.record.target else None,
        )
        for h in hits
    ]


def _image(session: Backend, config: LoopConfig) -> np.ndarray | None:
    """The agents' picture of the scene now, or None when `config.images` is off."""
    return session.image() if config.images else None


def run_loop(
    session: Backend,
    instruction: str,
    planner: Planner,
    monitor: Monitor | None,
    config: LoopConfig,
    *,
    task: Task | None = None,
    memory: SkillMemory | None = None,
    trace: Trace | None = None,
    progress: Callable[[int, int, float], None] | None = None,
) -> RunResult:
    """Run `config.trials` trials of `instruction`; see the module docstring."""
    trace = trace or Trace(None)
    robot = session.robot.name
    gripper = session.robot.gripper
    result = RunResult(instruction, session.scene.name, robot, task.name if task else None, [])
    result.perception = session.sensing.as_dict()
    for k in range(config.trials):
        seed = config.seed + k
        wall0 = time.perf_counter()
        tr = TrialResult(trial=k, seed=seed, success=None, skills_executed=0)
        try:
            if config.reset:  # else the caller has set the scene up (a chain resets once)
                session.reset(seed)
            else:  # the last run left the arm where its last skill ended: a path from there
                # to this task's first approach can cut through the furniture
                session.home()
            session.mark_start()  # for the oracle only
        except LinkLost as e:
            result.error = tr.stop_reason = f"the link to the robot is down: {e}"
            trace.event("run_error", k, 0, reason=result.error)
            tr.wall_s = time.perf_counter() - wall0
            result.trials.append(tr)
            break
        history: list[HistoryEntry] = []
        at_home = True  # where the next skill starts: home after a reset or a home(), else
        # wherever the last skill ended
        counted: set[str] = set()  # memory records whose outcome this trial has counted
        try:
            graph = first = session.graph()
            image = _image(session, config)
            trace.event("trial_start", k, 0, seed=seed, instruction=instruction)
            for step in range(config.max_skills):
                if progress is not None:
                    progress(k, step, time.perf_counter() - wall0)
                retrieved = _retrieve(memory, instruction, graph, robot, config.retrieve_k)
                ctx = PlannerContext(
                    instruction,
                    graph,
                    image,
                    robot,
                    gripper,
                    retrieved,
                    tuple(history),
                    first_graph=first,
                )
                proposal = planner.propose(ctx)
                trace.event(
                    "proposal",
                    k,
                    step,
                    proposal=proposal,
                    retrieved=[
                        {"id": r.record_id, "score": r.score, "reason": r.reason} for r in retrieved
                    ],
                )
                if isinstance(proposal, Stop):
                    tr.stop_reason = proposal.reason
                    break
                trace.image(k, step, "before", image)
                trace.graph(k, step, "before", graph)
                (report,) = session.run(proposal)[:1]
                started_at_home, at_home = at_home, False
                tr.skills_executed += 1
                trace.event("execution", k, step, report=report.to_dict())
                if report.status == "link_lost":  # no verdict, nothing remembered
                    raise LinkLost(report.reason)
                after = session.graph()
                image_after = _image(session, config)
                trace.image(k, step, "after", image_after)
                trace.graph(k, step, "after", after)
                verdict = _judge(
                    monitor,
                    instruction,
                    proposal,
                    report,
                    graph,
                    after,
                    image,
                    image_after,
                    robot,
                    gripper,
                    step,
                    history,
                    reset_allowed=config.reset,
                    started_at_home=started_at_home,
                )
                scored: dict[str, Any] = {}
                if monitor is not None and task is not None:  # scoring only: no agent sees it
                    done_now = session.task_done(task)
                    result.judgements.append((verdict.task_complete, done_now))
                    scored = {"oracle_task_done": done_now}
                trace.event("verdict", k, step, verdict=verdict, **scored)
                keep = verdict.refined or proposal
                if memory is not None and verdict.remember and record_id(keep) in counted:
                    # one trial counts once per skill: the same place proposed again after the
                    # monitor's success is not another success
                    trace.event("memory_skip", k, step, record=record_id(keep))
                elif memory is not None and verdict.remember:
                    node = after.node(keep.target_object) or graph.node(keep.target_object)
                    desc = ObjectDescriptor.from_node(node) if node is not None else None
                    try:
                        record, created = memory.add(
                            keep,
                            descriptor=desc,
                            success=verdict.outcome == "success",
                            embodiment=robot,
                        )
                    except OSError as e:
                        result.error = f"writing to the skill memory {memory.root} failed: {e}"
                        tr.stop_reason = result.error
                        trace.event("run_error", k, step, reason=result.error)
                        break
                    counted |= {record.id, record_id(keep)}
                    trace.event("memory_write", k, step, record=record.id, created=created)
                history.append(
                    HistoryEntry(
                        proposal, report.status, verdict.outcome, verdict.feedback, verdict.refined
                    )
                )
                if monitor is not None:
                    tr.judged_done = verdict.task_complete
                if verdict.outcome == "failure" and not verdict.reset:
                    # start the next attempt from the home posture, not from where this one stopped
                    at_home = session.home()
                    after = session.graph()
                    image_after = _image(session, config)
                    trace.event("home", k, step)
                graph, image = after, image_after
                if verdict.reset and not config.reset:
                    tr.stop_reason = "the monitor asked for a reset; this run allows none"
                    trace.event("reset_refused", k, step, reason=verdict.feedback)
                    break
                if verdict.reset:
                    tr.resets += 1
                    session.reset(seed)
                    at_home = True
                    graph = first = session.graph()
                    image = _image(session, config)
                    trace.event("reset", k, step, reason=verdict.feedback)
            else:
                tr.stop_reason = f"skill budget of {config.max_skills} used"
        except LinkLost as e:  # the next reset reconnects (or ends the run)
            tr.stop_reason = f"link lost: {e}"
            trace.event("link_lost", k, tr.skills_executed, reason=str(e))
        if result.error is not None:  # the trial did not finish: not scored, and the run ends
            tr.wall_s = time.perf_counter() - wall0
            result.trials.append(tr)
            break
        if task is not None:
            try:
                session.settle(0.5)
                tr.success = session.task_done(task)
            except LinkLost as e:  # the lab cannot score: the trial is not scored, the run ends
                result.error = f"the lab's scoring link is down: {e}"
                trace.event("run_error", k, tr.skills_executed, reason=result.error)
                tr.wall_s = time.perf_counter() - wall0
                result.trials.append(tr)
                break
            trace.event("oracle", k, tr.skills_executed, task=task.name, success=tr.success)
        tr.wall_s = time.perf_counter() - wall0
        result.trials.append(tr)
    trace.write_json("summary.json", result.summary())
    return result


def _judge(
    monitor: Monitor | None,
    instruction: str,
    skill: Skill,
    report: Any,
    before: SceneGraph,
    after: SceneGraph,
    img0: Any,
    img1: Any,
    robot: str,
    gripper: str,
    step: int,
    history: list[HistoryEntry],
    reset_allowed: bool = True,
    started_at_home: bool = True,
) -> Verdict:
    """The monitor's verdict; without a monitor, the executor's own status decides and
    nothing is refined (the paper's planner-only baselines)."""
    if monitor is None:
        ok = step_succeeded(skill, report)
        return Verdict(outcome="success" if ok else "failure", feedback=report.reason, remember=ok)
    ctx = MonitorContext(
        instruction,
        skill,
        report,
        before,
        after,
        diff(before, after),
        img0,
        img1,
        robot,
        gripper,
        step,
        tuple(history),
        reset_allowed=reset_allowed,
        started_at_home=started_at_home,
    )
    return monitor.evaluate(ctx)
