"""Termination: β(S) = TERMINATE iff every required relation holds and no forbidden one does."""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass

from mars_skills.scene.relation import Relation
from mars_skills.skill import Termination


@dataclass(frozen=True)
class TerminationCheck:
    """The verdict on one scene graph, with what is missing or violated (for the monitor)."""

    terminate: bool
    missing: tuple[Relation, ...]
    violated: tuple[Relation, ...]


def check_termination(rule: Termination, relations: Collection[Relation]) -> TerminationCheck:
    """Evaluate `rule` against the relations a scene graph states.

    An empty rule never terminates by itself (the skill then ends when its motion completes or
    at its timeout), as the paper allows.
    """
    held = set(relations)
    missing = tuple(r for r in rule.required if r not in held)
    violated = tuple(r for r in rule.forbidden if r in held)
    has_rule = bool(rule.required or rule.forbidden)
    return TerminationCheck(
        terminate=has_rule and not missing and not violated, missing=missing, violated=violated
    )
