"""Shared fixtures: compiled worlds are expensive, so each is built once per test session."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from collections.abc import Callable

import pytest

from mars_skills.sim.world import World

_WORLDS: dict[tuple[str, str, str], World] = {}


@pytest.fixture(scope="session")
def make_world() -> Callable[..., World]:
    """`make_world("calvin", "ur10e")` returns a cached World; reset it before use."""

    def make(scene: str, robot: str, vacuum_mode: str = "adhesion") -> World:
        key = (scene, robot, vacuum_mode)
        if key not in _WORLDS:
            _WORLDS[key] = World(scene, robot=robot, vacuum_mode=vacuum_mode)  # type: ignore[arg-type]
        return _WORLDS[key]

    return make
