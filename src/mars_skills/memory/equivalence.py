"""When two skills are the same: what the store treats as one record.

Two skills are equivalent when they act on the same target node with the same grasp candidate
and the same controller type, and their controller inputs and hyperparameters, grasp offset,
gripper policy, preconditions and termination agree field by field — strings, booleans and
list lengths exactly, numbers up to `Tolerance` (|a - b| <= abs + rel · max(|a|, |b|)).
Name, description and provenance do not count: the same behaviour written twice in other
words is one skill, and writing it again updates its statistics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from mars_skills.skill import Skill


@dataclass(frozen=True)
class Tolerance:
    """Numeric tolerance of equivalence: `abs` in the field's unit (1 mm for offsets in
    metres), `rel` relative (1 % for gains and speeds)."""

    abs: float = 1e-3
    rel: float = 1e-2


def bucket(skill: Skill) -> tuple[str, str, str]:
    """What must match exactly: (target node, grasp candidate, controller type)."""
    return (skill.target_object, skill.grasp_pose.candidate, skill.controller.type)


def _close(a: Any, b: Any, tol: Tolerance) -> bool:
    if isinstance(a, bool) or isinstance(b, bool) or a is None or b is None:
        return bool(a == b) and type(a) is type(b)
    if isinstance(a, int | float) and isinstance(b, int | float):
        fa, fb = float(a), float(b)
        if not (math.isfinite(fa) and math.isfinite(fb)):
            return fa == fb
        return abs(fa - fb) <= tol.abs + tol.rel * max(abs(fa), abs(fb))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_close(a[k], b[k], tol) for k in a)
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(_close(x, y, tol) for x, y in zip(a, b, strict=True))
    return bool(a == b)


def _behaviour(skill: Skill) -> dict[str, Any]:
    return skill.model_dump(
        mode="json",
        include={
            "grasp_pose",
            "controller",
            "gripper_policy",
            "preconditions",
            "termination",
            "timeout_s",
        },
    )


def equivalent(a: Skill, b: Skill, tol: Tolerance = Tolerance()) -> bool:
    """Whether `a` and `b` are the same behaviour (see the module docstring)."""
    if a.target_object != b.target_object or bucket(a) != bucket(b):
        return False
    return _close(_behaviour(a), _behaviour(b), tol)
