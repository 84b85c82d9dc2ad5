"""How well a perceived graph matches the truth graph: nodes, geometry, relations, states.

Nodes match by id first (sim segmentation names its objects), then the rest by Hungarian
assignment on centroid distance minus box IoU, accepted when IoU ≥ 0.1 or the centroids are
within 5 cm. Perceived relations are renamed through the matching (an unmatched node keeps a
name no truth node has, so its relations count as false). Binary relations (on_top_of,
inside, next_to, gripping) are scored as sets; states (is_open, is_left, is_pressed, is_on …)
as a per-object accuracy over the truth's articulated parts and lights. `score` returns
counts, so scores over many scenes add up (`summarize`: micro averages, pooled medians).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
from pydantic import BaseModel, ConfigDict
from scipy.optimize import linear_sum_assignment

from mars_skills.scene.boxes import YawBox, box_iou, canonical
from mars_skills.scene.graph import ObjectNode, SceneGraph
from mars_skills.scene.relation import BINARY_PREDICATES, Relation

MATCH_IOU = 0.1
MATCH_DIST_M = 0.05


class GraphScore(BaseModel):
    """Counts and per-match errors of one comparison (metres)."""

    model_config = ConfigDict(frozen=True)

    nodes_perceived: int
    nodes_truth: int
    nodes_matched: int
    centroid_errors_m: tuple[float, ...]
    free_centroid_errors_m: tuple[float, ...]
    ious: tuple[float, ...]
    relations_tp: int
    relations_fp: int
    relations_fn: int
    states_correct: int
    states_total: int
    errors: tuple[str, ...] = ()  # the wrong relations and states, for reading


def _box(n: ObjectNode) -> YawBox:
    return canonical(np.array(n.centroid_m), np.array(n.extents_m), n.yaw_rad)


def match_nodes(perceived: SceneGraph, truth: SceneGraph) -> dict[str, str]:
    """perceived id -> truth id."""
    t_ids = {n.id for n in truth.nodes}
    out = {n.id: n.id for n in perceived.nodes if n.id in t_ids}
    rest_p = [n for n in perceived.nodes if n.id not in out]
    rest_t = [n for n in truth.nodes if n.id not in out.values()]
    if not rest_p or not rest_t:
        return out
    cost = np.zeros((len(rest_p), len(rest_t)))
    ok = np.zeros_like(cost, dtype=bool)
    for i, p in enumerate(rest_p):
        bp = _box(p)
        for j, t in enumerate(rest_t):
            iou = box_iou(bp, _box(t))
            dist = float(np.linalg.norm(np.subtract(p.centroid_m, t.centroid_m)))
            cost[i, j] = dist - iou
            ok[i, j] = iou >= MATCH_IOU or dist <= MATCH_DIST_M
    cost[~ok] = 1e6
    for i, j in zip(*linear_sum_assignment(cost), strict=True):
        if ok[i, j]:
            out[rest_p[i].id] = rest_t[j].id
    return out


def _rename(r: Relation, m: dict[str, str]) -> Relation:
    sub = m.get(r.subject, r.subject if r.subject == "robot" else f"?{r.subject}")
    obj = (
        None
        if r.object is None
        else m.get(r.object, r.object if r.object == "robot" else f"?{r.object}")
    )
    return Relation(subject=sub, predicate=r.predicate, object=obj)


def score(
    perceived: SceneGraph,
    truth: SceneGraph,
    free: Iterable[str] = (),
    only: set[str] | None = None,
) -> GraphScore:
    """Compare two graphs. `free`: truth ids of free objects (their centroid errors are also
    reported apart); `only`: restrict the truth to these ids (e.g. the objects some camera
    sees) — perceived nodes matched to other truth nodes are then ignored."""
    m = match_nodes(perceived, truth)
    keep_t = {n.id for n in truth.nodes if only is None or n.id in only}
    m = {p: t for p, t in m.items() if t in keep_t}
    ignored = {p for p, t in match_nodes(perceived, truth).items() if t not in keep_t}
    p_nodes = {n.id: n for n in perceived.nodes if n.id not in ignored}
    t_nodes = {n.id: n for n in truth.nodes if n.id in keep_t}
    free = set(free)
    errs, free_errs, ious = [], [], []
    for pid, tid in sorted(m.items()):
        p, t = p_nodes[pid], t_nodes[tid]
        e = float(np.linalg.norm(np.subtract(p.centroid_m, t.centroid_m)))
        errs.append(e)
        if tid in free:
            free_errs.append(e)
        ious.append(box_iou(_box(p), _box(t)))
    p_rel = {
        _rename(r, m)
        for r in perceived.relations
        if r.predicate in BINARY_PREDICATES and r.subject not in ignored and r.object not in ignored
    }
    t_rel = {
        r
        for r in truth.relations
        if r.predicate in BINARY_PREDICATES
        and r.subject in keep_t | {"robot"}
        and (r.object or "") in keep_t | {"robot"}
    }
    wrong = [f"extra: {r}" for r in sorted(p_rel - t_rel, key=str)]
    wrong += [f"missed: {r}" for r in sorted(t_rel - p_rel, key=str)]
    inv = {t: p for p, t in m.items()}
    correct = total = 0
    for tid, t in sorted(t_nodes.items()):
        if t.articulation is None and t.light is None:
            continue
        total += 1
        want = {r.predicate for r in truth.relations if r.subject == tid and r.object is None}
        p_id = inv.get(tid)
        got = {
            r.predicate
            for r in perceived.relations
            if p_id and r.subject == p_id and r.object is None
        }
        if p_id is not None and want == got:
            correct += 1
        else:
            wrong.append(f"state {tid}: want {sorted(want)} got {sorted(got)}")
    return GraphScore(
        nodes_perceived=len(p_nodes),
        nodes_truth=len(t_nodes),
        nodes_matched=len(m),
        centroid_errors_m=tuple(errs),
        free_centroid_errors_m=tuple(free_errs),
        ious=tuple(ious),
        relations_tp=len(p_rel & t_rel),
        relations_fp=len(p_rel - t_rel),
        relations_fn=len(t_rel - p_rel),
        states_correct=correct,
        states_total=total,
        errors=tuple(wrong),
    )


def _ratio(a: int, b: int) -> float | None:
    return a / b if b else None


def _median(v: Sequence[float]) -> float | None:
    return float(np.median(v)) if len(v) else None


def summarize(scores: Sequence[GraphScore]) -> dict[str, float | int | None]:
    """Micro-averaged precision/recall/F1 and pooled medians over many comparisons."""
    s = lambda f: sum(getattr(x, f) for x in scores)  # noqa: E731
    pool = lambda f: [v for x in scores for v in getattr(x, f)]  # noqa: E731
    tp, fp, fn = s("relations_tp"), s("relations_fp"), s("relations_fn")
    prec, rec = _ratio(tp, tp + fp), _ratio(tp, tp + fn)
    f1 = 2 * prec * rec / (prec + rec) if prec and rec else None
    return {
        "graphs": len(scores),
        "node_precision": _ratio(s("nodes_matched"), s("nodes_perceived")),
        "node_recall": _ratio(s("nodes_matched"), s("nodes_truth")),
        "centroid_error_median_m": _median(pool("centroid_errors_m")),
        "centroid_error_p90_m": float(np.percentile(pool("centroid_errors_m"), 90))
        if pool("centroid_errors_m")
        else None,
        "free_object_centroid_error_median_m": _median(pool("free_centroid_errors_m")),
        "box_iou_mean": float(np.mean(pool("ious"))) if pool("ious") else None,
        "free_object_count": len(pool("free_centroid_errors_m")),
        "relation_precision": prec,
        "relation_recall": rec,
        "relation_f1": f1,
        "relations_truth": tp + fn,
        "articulation_accuracy": _ratio(s("states_correct"), s("states_total")),
        "articulation_states": s("states_total"),
    }
