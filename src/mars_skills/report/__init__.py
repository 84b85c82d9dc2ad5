"""Reports of runs: the HTML page of a trace (`mars report`), its charts, and the trace as a
Rerun recording (`mars report --rerun`, optional extra)."""

from mars_skills.report.page import render, write_report
from mars_skills.report.rerun import write_rerun
from mars_skills.report.run_trace import RunTrace, StepTrace, TrialTrace, load_run

__all__ = [
    "RunTrace",
    "StepTrace",
    "TrialTrace",
    "load_run",
    "render",
    "write_report",
    "write_rerun",
]
