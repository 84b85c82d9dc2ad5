"""A run folder read back (see `mars_skills.trace` for the layout): the summary, and per trial
its steps, each with the proposal, execution report, verdict, memory writes, resets and the
paths of its before/after images and graphs. The HTML page and the Rerun recording are both
drawn from this."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mars_skills.errors import MarsError
from mars_skills.outputs import TRACE_MARKER
from mars_skills.trace import read_events


@dataclass(frozen=True)
class StepTrace:
    """One step of a trial: what the planner proposed and what became of it."""

    trial: int
    step: int
    proposal: dict[str, Any]
    report: dict[str, Any] = field(default_factory=dict)  # `ExecutionReport.to_dict()`
    verdict: dict[str, Any] = field(default_factory=dict)
    memory_writes: tuple[dict[str, Any], ...] = ()
    resets: tuple[dict[str, Any], ...] = ()

    @property
    def is_stop(self) -> bool:
        return self.proposal.get("kind") == "stop"

    @property
    def telemetry(self) -> dict[str, Any]:
        return self.report.get("telemetry") or {}

    def file(self, name: str) -> str:
        """The run-folder-relative path of this step's `before`/`after` image or
        `before_graph`/`after_graph` document (which may not exist)."""
        ext = "json" if name.endswith("graph") else "png"
        return f"trial_{self.trial}/step_{self.step}_{name}.{ext}"


@dataclass(frozen=True)
class TrialTrace:
    trial: int
    seed: int | None
    success: bool | None  # the oracle's; None: unscored (or cut off before scoring)
    steps: tuple[StepTrace, ...]


@dataclass(frozen=True)
class RunTrace:
    root: Path
    summary: dict[str, Any]  # empty when the run did not write summary.json
    events: tuple[dict[str, Any], ...]
    trials: tuple[TrialTrace, ...]

    @property
    def error(self) -> str | None:
        """Why the run ended early, if it did."""
        found = self.summary.get("error") or next(
            (e.get("reason") for e in self.events if e["kind"] == "run_error"), None
        )
        return None if found is None else str(found)

    def graph(self, step: StepTrace, name: str) -> dict[str, Any] | None:
        """A step's `before_graph`/`after_graph` scene graph document, or None."""
        path = self.root / step.file(name)
        if not path.is_file():
            return None
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except json.JSONDecodeError:
            return None
        return doc if isinstance(doc, dict) else None


def _steps(trial: int, events: list[dict[str, Any]]) -> tuple[StepTrace, ...]:
    by_step: dict[int, dict[str, list[dict[str, Any]]]] = {}
    for e in events:
        by_step.setdefault(int(e["step"]), {}).setdefault(e["kind"], []).append(e)
    steps = []
    for step, kinds in sorted(by_step.items()):
        proposal = kinds.get("proposal", [{}])[0].get("proposal")
        if not isinstance(proposal, dict):
            continue
        steps.append(
            StepTrace(
                trial=trial,
                step=step,
                proposal=proposal,
                report=kinds.get("execution", [{}])[0].get("report") or {},
                verdict=kinds.get("verdict", [{}])[0].get("verdict") or {},
                memory_writes=tuple(kinds.get("memory_write", [])),
                resets=tuple(kinds.get("reset", [])),
            )
        )
    return tuple(steps)


def load_run(root: Path) -> RunTrace:
    """The run folder `root`; MarsError (one line, with the fix) for a folder that holds no
    trace or a damaged one."""
    if not (root / TRACE_MARKER).exists():
        raise MarsError(f"{root}: no {TRACE_MARKER}; pass a folder written by `mars run --out`")
    events = read_events(root)
    summary: dict[str, Any] = {}
    if (root / "summary.json").exists():
        where = root / "summary.json"
        try:
            summary = json.loads(where.read_text(encoding="utf-8"))
        except json.JSONDecodeError as bad:
            raise MarsError(f"{where}: not JSON ({bad.msg}); the trace is damaged") from None
        if not isinstance(summary, dict):
            raise MarsError(f"{where}: not a run summary (a JSON object)")
    by_trial: dict[int, list[dict[str, Any]]] = {}
    for e in events:
        by_trial.setdefault(int(e["trial"]), []).append(e)
    trials = []
    for trial, evs in sorted(by_trial.items()):
        start = next((e for e in evs if e["kind"] == "trial_start"), {})
        oracle = next((e for e in evs if e["kind"] == "oracle"), None)
        seed = start.get("seed")
        trials.append(
            TrialTrace(
                trial=trial,
                seed=None if seed is None else int(seed),
                success=None if oracle is None else bool(oracle["success"]),
                steps=_steps(trial, evs),
            )
        )
    return RunTrace(root=root, summary=summary, events=tuple(events), trials=tuple(trials))
