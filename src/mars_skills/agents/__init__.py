"""The planning and monitoring agents: protocols, offline (rule-based) and model-backed ones."""

from mars_skills.agents.offline import OfflineMonitor, OfflinePlanner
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

__all__ = [
    "HistoryEntry",
    "Monitor",
    "MonitorContext",
    "OfflineMonitor",
    "OfflinePlanner",
    "Planner",
    "PlannerContext",
    "Retrieved",
    "Stop",
    "Verdict",
]
