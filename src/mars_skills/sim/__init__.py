"""The simulated world: scene files, the MuJoCo world, cameras, and task oracles."""

from mars_skills.sim.scene_loader import builtin_scenes, load_scene, parse_scene
from mars_skills.sim.scene_spec import SceneSpec
from mars_skills.sim.snapshot import ObjectState, WorldSnapshot
from mars_skills.sim.world import World

__all__ = [
    "ObjectState",
    "SceneSpec",
    "World",
    "WorldSnapshot",
    "builtin_scenes",
    "load_scene",
    "parse_scene",
]
