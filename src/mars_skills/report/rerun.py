"""`mars report DIR --rerun FILE.rrd`: the trace as a Rerun recording (optional extra
`mars-skills[rerun]`, imported only here and only when asked for).

Entities, on the timelines `trial` and `step` (sequences) and `sim_time` (the sim seconds of
the run's skills, one after the other, trial after trial):
    camera/before, camera/after   the image before and after each skill (PNG, as traced)
    world/objects                 the perceived scene graph's boxes (before the skill; after it
                                  at the skill's end), labelled with node ids
    world/relations               one line per relation, subject centroid to object centroid,
                                  labelled with the predicate; scene/relations the same as text
    world/tcp_path                the TCP's start and end of each skill so far in the trial
    telemetry/peak_tcp_speed_m_s, telemetry/peak_contact_force_n   per skill (scalars)
    log/events                    the executor's status and the monitor's verdict per skill
The trace holds no depth frames, so the recording has none.
"""

from __future__ import annotations

import importlib
import math
from pathlib import Path
from typing import Any

from mars_skills.errors import MarsError
from mars_skills.report.run_trace import RunTrace, StepTrace, load_run

INSTALL_HINT = "install with: pip install 'mars-skills[rerun]'"


def import_rerun() -> Any:
    """The `rerun` module; MarsError with the install line when the SDK is missing."""
    try:
        return importlib.import_module("rerun")
    except ImportError:
        raise MarsError(f"--rerun needs the Rerun SDK (rerun-sdk); {INSTALL_HINT}") from None


def _log_graph(rr: Any, rec: Any, graph: dict[str, Any]) -> None:
    nodes = [n for n in graph.get("nodes", []) if n.get("centroid_m") and n.get("extents_m")]
    if not nodes:
        return
    rec.log(
        "world/objects",
        rr.Boxes3D(
            centers=[n["centroid_m"] for n in nodes],
            half_sizes=[[e / 2 for e in n["extents_m"]] for n in nodes],
            rotation_axis_angles=[
                rr.RotationAxisAngle(axis=[0.0, 0.0, 1.0], radians=float(n.get("yaw_rad") or 0.0))
                for n in nodes
            ],
            labels=[n["id"] for n in nodes],
        ),
    )
    where = {n["id"]: n["centroid_m"] for n in nodes}
    relations = [
        r
        for r in graph.get("relations", [])
        if r.get("subject") in where and r.get("object") in where
    ]
    text = "\n".join(f"{r['subject']} {r['predicate']} {r['object']}" for r in relations)
    rec.log("scene/relations", rr.TextDocument(text or "(no relations)"))
    if relations:
        rec.log(
            "world/relations",
            rr.LineStrips3D(
                [[where[r["subject"]], where[r["object"]]] for r in relations],
                labels=[r["predicate"] for r in relations],
            ),
        )


def _log_step(
    rr: Any, rec: Any, run: RunTrace, step: StepTrace, t0_s: float, path: list[list[float]]
) -> float:
    """Log one step from sim time `t0_s`; returns the sim time at its end."""
    duration = float(step.report.get("duration_s") or 0.0)
    rec.set_time("step", sequence=step.step)
    rec.set_time("sim_time", duration=t0_s)
    for name, label in (("before", "before"), ("after", "after")):
        if name == "after":
            rec.set_time("sim_time", duration=t0_s + duration)
        image = run.root / step.file(name)
        if image.is_file():
            rec.log(f"camera/{label}", rr.EncodedImage(path=image, media_type="image/png"))
        graph = run.graph(step, f"{name}_graph")
        if graph is not None:
            _log_graph(rr, rec, graph)
    tel = step.telemetry
    if tel:
        if not path:
            path.append([float(v) for v in tel["tcp_start_m"]])
        path.append([float(v) for v in tel["tcp_end_m"]])
        rec.log("world/tcp_path", rr.LineStrips3D([path], labels=["TCP"]))
        rec.log("world/tcp_path/points", rr.Points3D(path))
        rec.log("telemetry/peak_tcp_speed_m_s", rr.Scalars([float(tel["tcp_max_speed_m_s"])]))
        rec.log("telemetry/peak_contact_force_n", rr.Scalars([float(tel["peak_contact_force_n"])]))
    verdict = step.verdict.get("outcome", "no verdict")
    rec.log(
        "log/events",
        rr.TextLog(
            f"step {step.step} {step.proposal.get('name', '')}: executor "
            f"{step.report.get('status', '')} ({step.report.get('reason', '')}); monitor "
            f"{verdict}: {step.verdict.get('feedback', '')}",
            level="INFO" if verdict != "failure" else "WARN",
        ),
    )
    return t0_s + duration if math.isfinite(duration) else t0_s


def write_rerun(root: Path, out: Path) -> Path:
    """Write the run folder `root` as a Rerun recording `out` (.rrd); returns `out`.
    MarsError when the SDK is missing (with the install line) or the trace is unreadable."""
    rr = import_rerun()
    run = load_run(root)
    rec = rr.RecordingStream("mars-skills", recording_id=str(root.resolve()))
    out.parent.mkdir(parents=True, exist_ok=True)
    rec.save(out)
    t_s = 0.0  # one sim clock over the run, so trials do not overlap on `sim_time`
    try:
        for trial in run.trials:
            rec.set_time("trial", sequence=trial.trial)
            path: list[list[float]] = []
            for step in trial.steps:
                if step.is_stop:
                    rec.set_time("step", sequence=step.step)
                    rec.log(
                        "log/events",
                        rr.TextLog(f"planner stops: {step.proposal.get('reason', '')}"),
                    )
                    continue
                t_s = _log_step(rr, rec, run, step, t_s, path)
            if trial.success is not None:
                rec.log(
                    "log/events", rr.TextLog(f"trial {trial.trial}: oracle success {trial.success}")
                )
    finally:
        rec.flush()
        rec.disconnect()
    return out
