"""Retrieval: the k stored skills most useful for an instruction, a target object and a robot.

    relevance = (w_text·text + w_object·object + w_embodiment·embodiment) / Σw
    score     = relevance · (1 - w_success + w_success · success)

each part in [0, 1]; the object and embodiment parts are left out (with their weights) when
the query has no target or no embodiment. The score reads as "relevant, and likely to work":
a skill that keeps failing sinks however well its words match, an untried one counts as
even odds. A skill that holds a closed-top object by its top grasp is scaled by
`Weights.top_grasp_on_open_top` (0.5) for a target with an open top: as grasps.py says, an
open top gives a suction cup nothing to seal on (and fingers only a rim) — the paper's reason
why the cup and the concave box need side grasps. (A top grasp learned on an open object,
such as sealing on a cup's floor from inside, has proved itself there and is not scaled.)

- text: BM25 of the instruction against the skill's name, description, learning instruction
  and task, target words (text.py), normalised so the best match is 1. With a target, the
  target's own label words are taken out of the instruction first: the object part judges
  the object, so "cup" in "pick up the cup" cannot match the "suction cup" of a cube skill;
- object: similarity of the query's target to the object the skill was learned on —
  0.35 same label (word overlap, synonyms folded: a mug is a cup), 0.3 same top (open/closed;
  0.5 if either is unknown), 0.2 same joint kind (none = none), 0.15 size
  exp(-mean |Δ log(long side, short side, height)| / 0.6) (0.5 if unknown) — so a skill
  learned on the open concave box outranks one learned on the solid cube for a cup;
- success: the Laplace-smoothed success rate (successes + 1) / (attempts + 2);
- embodiment: 1 if the skill ran or was learned on this robot, 0.5 on a robot with the same
  gripper kind or when the skill names none, else 0.

The index (`SkillIndex`) is built from the documents and cached by the store until the
directory listing changes; `reason` names what contributed.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from mars_skills.memory.record import ObjectDescriptor, SkillRecord
from mars_skills.memory.store import SkillMemory
from mars_skills.memory.text import BM25, TextScorer, terms

TextModel = Callable[[Sequence[str]], TextScorer]
_OBJECT_W = {"label": 0.35, "top": 0.3, "joint": 0.2, "size": 0.15}
SIZE_SCALE = 0.6


@dataclass(frozen=True)
class Weights:
    """`text`, `object`, `embodiment`: weights of the relevance parts (non-negative, any
    scale; normalised over the parts the query has). `success`: the share of the score that
    the success rate scales, in [0, 1] (0: ignore reliability; 1: score ∝ success rate).
    `top_grasp_on_open_top`: the factor for a skill that holds a closed-top object by the top
    grasp when the query's target has an open top (1: no penalty)."""

    text: float = 0.45
    object: float = 0.45
    embodiment: float = 0.1
    success: float = 0.5
    top_grasp_on_open_top: float = 0.5


@dataclass(frozen=True)
class ScoreParts:
    """The parts of one hit's score, each in [0, 1]; None when the query lacked it."""

    text: float
    object: float | None
    success: float
    embodiment: float | None


@dataclass(frozen=True)
class Hit:
    """One result: the record, its score in [0, 1], the reason in words, the score's parts."""

    record: SkillRecord
    score: float
    reason: str
    parts: ScoreParts


def record_text(record: SkillRecord) -> str:
    """What the text part indexes: name and learning instruction twice (they say what the
    skill is for), description, task, target name and descriptions."""
    s, p = record.skill, record.skill.provenance
    return " ".join(
        (
            s.name,
            s.name,
            s.description,
            p.instruction,
            p.instruction,
            p.task,
            s.target_object,
            s.target_object_description,
            record.target.label,
        )
    )


def without_words(instruction: str, label: str) -> str:
    """`instruction` without the words of `label` (synonyms folded): the object part scores
    the target, so its name must not also match text such as "suction cup"."""
    drop = set(terms(label))
    return " ".join(w for w in instruction.split() if not (set(terms(w)) & drop))


def _top_grasp_on_closed_top(record: SkillRecord) -> bool:
    """Whether the skill holds its target by the top grasp (it closes the gripper on it, or
    carries it and opens) and learned that on an object with a closed top."""
    s = record.skill
    holds = s.gripper_policy.mode not in ("always_open", "always_closed")
    return holds and s.grasp_pose.candidate == "top" and record.target.top == "closed"


def _size_features(d: ObjectDescriptor) -> np.ndarray:
    if d.extents_m is None:
        return np.full(3, np.nan)
    x, y, z = d.extents_m
    return np.log(np.array([max(x, y), min(x, y), z]))


def _label_terms(label: str) -> frozenset[str]:
    return frozenset(terms(label))


@functools.cache
def _gripper(robot: str) -> str | None:
    from mars_skills.robots import ROBOTS  # imports MuJoCo: only when robot names differ

    spec = ROBOTS.get(robot.lower())
    return spec.gripper if spec is not None else None


class SkillIndex:
    """Everything search needs of the records, as arrays (n = number of records)."""

    def __init__(self, records: Sequence[SkillRecord], text_model: TextModel = BM25.fit) -> None:
        self.records = tuple(records)
        self.text = text_model([record_text(r) for r in self.records])
        labels = [_label_terms(r.target.label) for r in self.records]
        self._label_sets = sorted(set(labels), key=sorted)
        position = {s: i for i, s in enumerate(self._label_sets)}
        self.label_group = np.array([position[s] for s in labels], dtype=int)
        top = {"open": 1.0, "closed": 0.0, "unknown": np.nan}
        self.top = np.array([top[r.target.top] for r in self.records], dtype=float)
        self.joint = np.array([r.target.articulation or "" for r in self.records], dtype=object)
        self.size = np.array([_size_features(r.target) for r in self.records]).reshape(-1, 3)
        self.success = np.array([r.stats.success_rate for r in self.records], dtype=float)
        self.closed_top_grasp = np.array(
            [_top_grasp_on_closed_top(r) for r in self.records], dtype=bool
        )
        emb = [r.embodiments for r in self.records]
        self._emb_sets = sorted(set(emb), key=sorted)
        where = {s: i for i, s in enumerate(self._emb_sets)}
        self.emb_group = np.array([where[s] for s in emb], dtype=int)

    def __len__(self) -> int:
        return len(self.records)

    def object_parts(self, target: ObjectDescriptor) -> dict[str, np.ndarray]:
        """(n,) similarity per object feature (keys as `_OBJECT_W`)."""
        q = _label_terms(target.label)
        overlap = np.array(
            [len(q & s) / len(q | s) if q | s else 0.0 for s in self._label_sets], dtype=float
        )
        label = overlap[self.label_group] if len(self) else np.zeros(0)
        if target.top == "unknown":
            top = np.full(len(self), 0.5)
        else:
            want = 1.0 if target.top == "open" else 0.0
            top = np.where(np.isnan(self.top), 0.5, (self.top == want).astype(float))
        joint = (self.joint == (target.articulation or "")).astype(float)
        if target.extents_m is None:
            size = np.full(len(self), 0.5)
        else:
            delta = np.abs(self.size - _size_features(target)).mean(axis=1)
            size = np.where(np.isnan(delta), 0.5, np.exp(-np.nan_to_num(delta) / SIZE_SCALE))
        return {"label": label, "top": top, "joint": joint, "size": size}

    def embodiment_part(self, robot: str) -> np.ndarray:
        """(n,) embodiment match of every record for `robot`."""
        name = robot.lower()
        per_set = np.array([_embodiment_score(s, name) for s in self._emb_sets], dtype=float)
        return per_set[self.emb_group] if len(self) else np.zeros(0)


def _embodiment_score(names: frozenset[str], robot: str) -> float:
    if robot in names:
        return 1.0
    if not names:
        return 0.5
    g = _gripper(robot)
    return 0.5 if g is not None and any(_gripper(n) == g for n in names) else 0.0


def _object_reason(parts: dict[str, np.ndarray], i: int, record: SkillRecord) -> str:
    t = record.target
    notes = []
    if parts["label"][i] >= 0.999:
        notes.append(f"same object {t.label!r}")
    elif parts["label"][i] > 0:
        notes.append(f"label overlaps {t.label!r}")
    else:
        notes.append(f"learned on {t.label or record.skill.target_object!r}")
    if parts["top"][i] == 1.0:
        notes.append(f"{t.top} top like it")
    elif parts["top"][i] == 0.0:
        notes.append(f"top differs ({t.top})")
    notes.append(f"joint {t.articulation}" if t.articulation else "no joint")
    if parts["joint"][i] == 0.0:
        notes[-1] += " (differs)"
    notes.append(f"size {parts['size'][i]:.2f}")
    return ", ".join(notes)


def search(
    source: SkillMemory | SkillIndex | Sequence[SkillRecord],
    instruction: str,
    target: ObjectDescriptor | None = None,
    embodiment: str | None = None,
    k: int = 5,
    weights: Weights = Weights(),
    text_model: TextModel = BM25.fit,
) -> list[Hit]:
    """The `k` best records for the query, best first (see the module docstring). A
    `SkillMemory` source reuses its cached index (rebuilt when its directory changed), a
    `SkillIndex` is used as it is, a sequence of records is indexed anew.
    Empty memory or k < 1: []."""
    if isinstance(source, SkillMemory):
        key = f"retrieval.SkillIndex/{getattr(text_model, '__qualname__', repr(text_model))}"
        index = source.derived(key, lambda records: SkillIndex(records, text_model))
    elif isinstance(source, SkillIndex):
        index = source
    else:
        index = SkillIndex(source, text_model)
    n = len(index)
    if n == 0 or k < 1:
        return []
    query = instruction if target is None else without_words(instruction, target.label)
    text = index.text.scores(query)
    total = weights.text * text
    weight_sum = weights.text
    obj_parts: dict[str, np.ndarray] | None = None
    obj = emb = None
    if target is not None:
        obj_parts = index.object_parts(target)
        obj = np.zeros(n)
        for name, w in _OBJECT_W.items():
            obj = obj + w * obj_parts[name]
        total = total + weights.object * obj
        weight_sum += weights.object
    if embodiment:
        emb = index.embodiment_part(embodiment)
        total = total + weights.embodiment * emb
        weight_sum += weights.embodiment
    relevance = total / weight_sum if weight_sum > 0 else total
    total = relevance * (1.0 - weights.success + weights.success * index.success)
    misfit = np.zeros(n, dtype=bool)
    if target is not None and target.top == "open":
        misfit = index.closed_top_grasp
        total = np.where(misfit, weights.top_grasp_on_open_top * total, total)
    k = min(k, n)
    best = np.argpartition(-total, k - 1)[:k]
    best = best[np.lexsort((best, -total[best]))]  # score descending, then stable by position
    hits = []
    for i in best:
        record = index.records[i]
        used = index.text.explain(query, int(i))
        reasons = [
            f"text {text[i]:.2f} ({', '.join(used)})" if used else "text 0 (no shared words)"
        ]
        if obj is not None and obj_parts is not None:
            reasons.append(f"object {obj[i]:.2f} ({_object_reason(obj_parts, int(i), record)})")
        st = record.stats
        reasons.append(f"success {index.success[i]:.2f} ({st.successes}/{st.attempts})")
        if misfit[i]:
            reasons.append("top grasp learned on a closed top, but the target's is open")
        if emb is not None and embodiment:
            how = {1.0: "match", 0.5: "same gripper kind or unknown", 0.0: "other robot"}
            reasons.append(f"embodiment {emb[i]:.1f} ({how.get(float(emb[i]), '')})")
        hits.append(
            Hit(
                record=record,
                score=float(total[i]),
                reason="; ".join(reasons),
                parts=ScoreParts(
                    text=float(text[i]),
                    object=None if obj is None else float(obj[i]),
                    success=float(index.success[i]),
                    embodiment=None if emb is None else float(emb[i]),
                ),
            )
        )
    return hits


def describe(hit: Hit) -> dict[str, object]:
    """A hit as plain JSON data (CLI --json)."""
    r = hit.record
    return {
        "id": r.id,
        "name": r.skill.name,
        "score": round(hit.score, 4),
        "reason": hit.reason,
        "parts": {
            k: (None if v is None else round(v, 4))
            for k, v in vars(hit.parts).items()
            if not (isinstance(v, float) and math.isnan(v))
        },
        "target": r.skill.target_object,
        "embodiments": sorted(r.embodiments),
    }
