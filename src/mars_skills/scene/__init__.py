"""The 3D scene graph: nodes (objects) and relations, built from RGB-D by perception."""

from mars_skills.scene.relation import (
    BINARY_PREDICATES,
    ROBOT_NODE,
    STATE_PREDICATES,
    Predicate,
    Relation,
)

__all__ = ["BINARY_PREDICATES", "ROBOT_NODE", "STATE_PREDICATES", "Predicate", "Relation"]
