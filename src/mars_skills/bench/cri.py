"""`mars bench cri`: the CRI link on loopback against the lab's controller simulator.

Measures what a real-time client depends on: the command round trip (send `CMD DOUT`, wait
for its CMDACK; median and p99 in ms), the STATUS rate the client receives, and a soak: for
`seconds` the client jogs the arm back and forth while its keep-alive runs, and the lab reports
the longest silence it saw from the client (a lapse would be ≥ the watchdog's 1 s and drop
control). Both ends run in this process, each with its own threads and real sockets.
"""

from __future__ import annotations

import statistics
import time
from typing import Any

import numpy as np

from mars_skills.backends.cri.client import CRIClient
from mars_skills.errors import MarsError
from mars_skills.lab import CRIControllerSim
from mars_skills.sim.world import World

JOG_PCT = 5.0
"""Soak jog speed, % of the joint maximum (the arm sways ±, well inside its limits)."""


def run(seconds: float = 30.0, commands: int = 500, status_rate_hz: float = 20.0) -> dict[str, Any]:
    """The figures above; MarsError if the client cannot take control of the lab."""
    world = World("tabletop", robot="rebel")
    with CRIControllerSim(world, "127.0.0.1", 0, status_rate_hz=status_rate_hz) as lab:
        client = CRIClient("127.0.0.1", lab.port, alive_rate_hz=20.0)
        client.connect()
        try:
            ready = client.take_control()
            if not ready.ok:
                raise MarsError(f"the lab did not hand over control: {ready.reason}")
            round_trips_ms = []
            for i in range(commands):
                t0 = time.perf_counter()
                result = client.set_dout(1, i % 2 == 0)
                if not result.ok:
                    raise MarsError(f"CMD DOUT failed after {i} commands: {result.reason}")
                round_trips_ms.append(1000.0 * (time.perf_counter() - t0))
            messages0, t0 = client.stats.messages, time.monotonic()
            status0 = client.status
            statuses = 0
            seen = status0.received_s if status0 else 0.0
            while time.monotonic() - t0 < seconds:
                phase = int((time.monotonic() - t0) / 2.0) % 2
                client.jog([JOG_PCT if phase else -JOG_PCT, 0, 0, 0, 0, 0])
                sample = client.wait_status(0.5)
                if sample is not None and sample.received_s != seen:
                    statuses, seen = statuses + 1, sample.received_s
            client.jog([0.0] * 6)
            elapsed = time.monotonic() - t0
            gaps = lab.rx_gaps_s()
            link, active = client.link, client.active
            messages = client.stats.messages - messages0
        finally:
            client.close()
    rt = np.array(round_trips_ms)
    return {
        "benchmark": "cri",
        "link": "loopback TCP, our CRIClient against the lab's CRIControllerSim (mars lab serve)",
        "commands": commands,
        "round_trip_ms": {
            "median": round(float(statistics.median(round_trips_ms)), 3),
            "p99": round(float(np.percentile(rt, 99)), 3),
            "max": round(float(rt.max()), 3),
        },
        "status_rate_hz": {"configured": status_rate_hz, "received": round(statuses / elapsed, 2)},
        "messages_per_s": round(messages / elapsed, 1),
        "soak_s": round(elapsed, 1),
        "keepalive_max_gap_ms": round(1000.0 * max(gaps.values(), default=float("nan")), 1),
        "watchdog_s": lab.watchdog_s,
        "control_kept": bool(active) and link.state == "connected",
        "link_state": link.state,
    }
