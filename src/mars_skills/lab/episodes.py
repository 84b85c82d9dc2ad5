"""The lab's episode and scoring channel: the `LAB` requests of the camera link, answered
from the simulated lab (`backends/camera_link.py` documents the wire format).

In a real lab a person resets the scene and nobody scores; the simulated lab does both on
request, for evaluation only: `RESET` puts the world in a seed's state and a task's declared
start, `MARK` takes the start a task is scored against, `SCORE` judges a task on simulator
ground truth. `HELLO` tells a client the scene file's declarations (what a lab has on disk
anyway), so `mars run --backend …` needs no `--scene`.
"""

from __future__ import annotations

import json
import math
from typing import Any

from mars_skills.errors import MarsError
from mars_skills.lab.cri_server import CRIControllerSim
from mars_skills.sim.tasks import get_task
from mars_skills.sim.tasks.task import StartState
from mars_skills.sim.world import World

REQUESTS = ("HELLO", "RESET <json>", "MARK", "SCORE <task>")


class LabEpisodes:
    """Answers `LAB` requests for `lab` (a started `CRIControllerSim`); `noise` is the sensor
    preset its cameras render with (reported by HELLO)."""

    def __init__(self, lab: CRIControllerSim, noise: str) -> None:
        self.lab, self.noise = lab, noise

    def answer(self, request: str) -> str:
        verb, _, rest = request.partition(" ")
        world = self.lab.world
        if verb == "HELLO" and not rest:
            scene = world.scene.model_dump(mode="json", by_alias=True, exclude_none=True)
            return _json(
                {
                    "scene": scene,
                    "robot": world.robot.name,
                    "seed": self.lab.seed,
                    "noise": self.noise,
                }
            )
        if verb == "RESET":
            seed, task, overrides = _reset_request(rest)
            start = StartState()
            if task is not None:
                start = get_task(world.scene, task, world.robot.name).start
            start = _override(start, overrides, world)
            self.lab.reset(seed, start, task)
            return _json({"seed": seed, "task": task})
        if verb == "MARK" and not rest:
            self.lab.mark()
            return _json({"marked": True})
        if verb == "SCORE" and rest:
            return _json({"task": rest, "done": self.lab.score(rest)})
        raise MarsError(f"unknown LAB request {request[:60]!r}; valid: {', '.join(REQUESTS)}")


def _json(value: dict[str, Any]) -> str:
    return json.dumps(value, separators=(",", ":"))


def _reset_request(text: str) -> tuple[int, str | None, dict[str, float]]:
    try:
        raw = json.loads(text)
    except json.JSONDecodeError:
        raw = None
    if not isinstance(raw, dict) or not isinstance(raw.get("seed"), int):
        raise MarsError(
            'LAB RESET needs a JSON object {"seed": int, "task": name or null, "set": {...}}'
        )
    task = raw.get("task")
    overrides = raw.get("set") or {}
    if task is not None and not isinstance(task, str):
        raise MarsError("LAB RESET: task must be a task name or null")
    if not isinstance(overrides, dict) or not all(
        isinstance(v, int | float | bool) and math.isfinite(float(v)) for v in overrides.values()
    ):
        raise MarsError("LAB RESET: set must map names to numbers (joints) or booleans (lights)")
    return raw["seed"], task, overrides


def _override(start: StartState, overrides: dict[str, Any], world: World) -> StartState:
    """`start` with `mars run --set` values: a number within a jointed part's range, a bool
    for a light."""
    joints, lights = dict(start.joints), dict(start.indicators)
    names = world.articulation_names()
    for name, value in overrides.items():
        if isinstance(value, bool):
            lights[name] = value
        elif name in names:
            lo, hi = world.articulation_range(name)
            if not lo <= float(value) <= hi:
                unit = world.articulation_unit(name)
                raise MarsError(
                    f"--set {name}={value}: {name} moves from {lo:g} to {hi:g} {unit}; "
                    f"{value} is outside that range"
                )
            joints[name] = float(value)
        else:
            valid = ", ".join(names)
            raise MarsError(f"--set {name!r}: no jointed part of that name; valid: {valid}")
    return StartState(joints, lights, start.held)
