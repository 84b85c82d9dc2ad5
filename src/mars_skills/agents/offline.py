"""The offline agents: a rule-based planner and a monitor that searches the skill space.

They are not language models. The planner grounds the instruction in the scene graph
(`intent.py`), prefers a retrieved skill for the current step, else a template
(`templates.py`), and follows the monitor's refined skill after a failure. The monitor judges
success only from the perceived graph and the execution report (`goals.py`), names what went
wrong, and proposes the next variant from a seeded, ordered search over the skill's grasp
candidate, grasp depth, approach, motion distance and speed.
"""

from __future__ import annotations

import contextlib
import random
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from mars_skills.agents.goals import goal_reached, step_kind, step_succeeded, turn_commanded_deg
from mars_skills.agents.grasp_search import (
    DESCENT_HIT,
    adapt_pick,
    adapt_place,
    family_variants,
    place_variants,
)
from mars_skills.agents.intent import GroundingError, Intent, ground
from mars_skills.agents.protocol import (
    HistoryEntry,
    MonitorContext,
    PlannerContext,
    Stop,
    Verdict,
)
from mars_skills.agents.reference import covered_now
from mars_skills.agents.set_down import lower_of, set_down
from mars_skills.agents.slide_out import is_slide_out, roofed, slide_out
from mars_skills.agents.templates import first_skill, is_release, release
from mars_skills.agents.words import direction_said
from mars_skills.control.report import Telemetry
from mars_skills.memory import ObjectDescriptor
from mars_skills.scene.graph import SceneGraph
from mars_skills.scene.grasps import PARALLEL_OPENING_M
from mars_skills.scene.relation import Relation
from mars_skills.skill import Skill

MAX_FAILURES_PER_STEP = 6
# (turn about the object from the side facing the robot, deg; downward pitch, deg): side
# grasps an arm can reach when a level one puts a joint at its limit; faces snapped every 45°
FACING_TRIES = ((0, 7.0), (45, 7.0), (-45, 7.0), (0, 12.0))
MAX_SLIDE_OUTS = 2  # slide-outs tried on one object before its pick goes ahead anyway
RESET_AFTER = 4  # consecutive failures after which the monitor asks for a reset


def _retarget(
    skill: Skill,
    intent: Intent,
    robot: str,
    graph: SceneGraph | None = None,
    learned_extents: tuple[float, float, float] | None = None,
) -> Skill:
    """A remembered skill applied to this instruction's objects (the transfer step). A grasp
    depth learned on another object is scaled to the new object's height (a top grasp into an
    open box of 7 cm becomes one into a cup of 10 cm)."""
    old = skill.target_object
    doc = skill.model_dump(mode="json")
    node = graph.node(intent.target) if graph is not None else None
    if (
        old != intent.target
        and node is not None
        and learned_extents is not None
        and doc["grasp_pose"]["candidate"] == "top"
        and learned_extents[2] > 0
    ):
        off = doc["grasp_pose"]["offset_m"]
        ratio = node.extents_m[2] / learned_extents[2]
        doc["grasp_pose"]["offset_m"] = [off[0], off[1], round(off[2] * ratio, 4)]
        for w in doc["controller"]["inputs"]["waypoints"]:
            if w.get("reference") == "grasp" and w.get("frame", "grasp") == "grasp":
                w["offset_m"] = [
                    w["offset_m"][0],
                    w["offset_m"][1],
                    round(w["offset_m"][2] * max(ratio, 1.0), 4),
                ]
    doc["target_object"] = intent.target
    if old != intent.target:
        doc["name"] = f"{skill.name}__on_{intent.target}"
        doc["provenance"]["parent"] = skill.name
    for w in doc["controller"]["inputs"]["waypoints"]:
        if w.get("object") == old:
            w["object"] = intent.target
        elif w.get("object") and intent.destination and step_kind(skill) == "place":
            w["object"] = intent.destination
    for key in ("preconditions",):
        doc[key] = [r for r in doc[key] if r.get("object") in (None, intent.target)]
    rule = doc["termination"]
    for part in ("required", "forbidden"):
        for r in rule.get(part, []):
            if r.get("subject") == old:
                r["subject"] = intent.target
            if r.get("object") == old:
                r["object"] = intent.target
    doc["provenance"]["embodiment"] = robot
    return Skill.model_validate(doc)


INSIDE_DEPTH = 0.3  # a top grasp deeper than this share of the object's height reaches inside
SAME_HEIGHT = 0.3  # a place is reused for an object whose height differs by at most this share


# families whose one skill is the whole act (not a pick or a place that others share)
_ACTING = {
    "push",
    "rotate",
    "slide_door",
    "open_drawer",
    "close_drawer",
    "press_button",
    "switch_light",
}


def _family_of(skill: Skill, graph: SceneGraph) -> str | None:
    """The family of the instruction `skill` was learned for, read in this scene; None when
    it names what this scene does not have."""
    try:
        return ground(skill.provenance.instruction, graph).family
    except GroundingError:
        return None


def _fits(
    skill: Skill,
    intent: Intent,
    graph: SceneGraph,
    learned_extents: tuple[float, float, float] | None,
) -> bool:
    """Whether a remembered skill can mean the same for this instruction's objects: one
    learned for the other direction (left/right, on/off) never; a grasp
    into an open top only for another open-topped object, a place only onto the destination
    it was learned for and with an object of about the same height (its lowering distance is
    fixed in its waypoints)."""
    if intent.direction:  # a turn, push or slide learned one way is no skill for the other
        learned = direction_said(skill.provenance.instruction)
        if learned and learned != intent.direction:
            return False
    # a push is no slide of a door, a turn no press: only pick and place steps carry over
    # between families (a pick learned for a place serves a lift)
    was = _family_of(skill, graph)
    if was is not None and was != intent.family and {was, intent.family} & _ACTING:
        return False
    node = graph.node(intent.target)
    kind = step_kind(skill)
    g = skill.grasp_pose
    inside = (
        g.candidate == "top"
        and learned_extents is not None
        and g.offset_m[2] > INSIDE_DEPTH * learned_extents[2]
    )
    if kind == "pick" and inside:
        return node is not None and ObjectDescriptor.from_node(node).top == "open"
    if kind == "place":
        at = [w for w in skill.controller.inputs.waypoints if w.reference == "object"]
        if at and at[-1].object != intent.destination:
            return False
        off = at[-1].offset_m if at and at[-1].frame == "world" else None
        if off is not None and covered_now(graph, at[-1].object or "", (off[0], off[1])):
            return False  # learned with a door elsewhere: it lets go where the door is now
        if node is not None and learned_extents is not None and learned_extents[2] > 0:
            change = abs(node.extents_m[2] - learned_extents[2]) / learned_extents[2]
            return change <= SAME_HEIGHT
    return True


class OfflinePlanner:
    """Rule-based planning agent (see the module docstring)."""

    def __init__(self, min_retrieval_score: float = 0.35) -> None:
        self.min_retrieval_score = min_retrieval_score

    def propose(self, ctx: PlannerContext) -> Skill | Stop:
        graph0 = ctx.first_graph or ctx.graph
        try:
            intent = ground(ctx.instruction, graph0)
        except GroundingError as e:
            return Stop(reason=str(e), failed=True)
        last = ctx.history[-1] if ctx.history else None
        holding = next(
            (
                r.object
                for r in ctx.graph.relations
                if r.subject == "robot" and r.predicate == "gripping"
            ),
            None,
        )
        if goal_reached(intent, ctx.graph, graph0, _turned_deg(ctx.history, intent)):
            let_go = self._release(ctx, intent, holding)
            return let_go or Stop(reason="the scene graph shows the instruction is done")
        picked = next(
            (
                h.skill
                for h in reversed(ctx.history)
                if h.outcome == "success" and step_kind(h.skill) == "pick"
            ),
            None,
        )
        grasp = None if picked is None else picked.grasp_pose.model_dump(mode="json")
        want = first_skill(intent, ctx.graph, ctx.robot, holding, grasp)
        if intent.family == "unstack" and holding == intent.target:
            # taken off: set it down beside the object it stood on, so the arm is free
            lower = lower_of(graph0, intent.target)
            now = ctx.graph.node(lower.id) if lower is not None else None
            if now is not None:
                want = set_down(intent, ctx.graph, ctx.robot, grasp, now) or want
        kind = step_kind(want)
        if kind == "pick" and (why := ungraspable(ctx.graph, want.target_object)):
            return Stop(reason=why, failed=True)
        if kind == "pick":
            want = adapt_pick(want, ctx.graph)  # a grasp family the shape needs
            if (out := self._slide_out_first(ctx, intent, want)) is not None:
                return out
        elif kind == "place":
            want = adapt_place(want, ctx.graph)  # the object held off the TCP
        fails = 0
        for h in reversed(ctx.history):
            if h.outcome == "success" or step_kind(h.skill) != kind:
                break
            fails += 1
        if fails >= MAX_FAILURES_PER_STEP:
            return Stop(reason=f"{fails} attempts at the {kind} step failed", failed=True)
        if (
            last is not None
            and last.outcome == "failure"
            and last.refined is not None
            and step_kind(last.refined) == kind
        ):
            return last.refined
        tried = {h.skill.name for h in ctx.history if h.outcome == "failure"}
        for r in ctx.retrieved:
            if r.score < self.min_retrieval_score or step_kind(r.skill) != kind:
                continue
            if is_release(r.skill) or is_slide_out(r.skill):
                continue
            if not _fits(r.skill, intent, ctx.graph, r.target_extents_m):
                continue
            skill = _retarget(r.skill, intent, ctx.robot, ctx.graph, r.target_extents_m)
            if kind == "place" and grasp is not None:  # carry it the way it was picked
                skill = skill.model_copy(update={"grasp_pose": picked.grasp_pose})  # type: ignore[union-attr]
            if skill.name not in tried:
                return skill
        return want

    def _slide_out_first(self, ctx: PlannerContext, intent: Intent, pick: Skill) -> Skill | None:
        """A slide-out before picking an object a roof hangs over (`slide_out.roofed`), unless
        two were tried on it already; None when the pick can go ahead."""
        t = pick.target_object
        if not roofed(ctx.graph, t):
            return None
        tries = sum(1 for h in ctx.history if is_slide_out(h.skill) and h.skill.target_object == t)
        if tries >= MAX_SLIDE_OUTS:
            return None
        return slide_out(replace(intent, target=t), ctx.graph, ctx.robot)

    def _release(self, ctx: PlannerContext, intent: Intent, holding: str | None) -> Skill | None:
        """Let go of what the gripper still holds once the goal is reached (a drawer's handle,
        a turned block), unless holding it is the goal (a lift): the next instruction of a
        chain starts with the arm free. None when nothing is held, or the skill that took it
        is not in this trial's history, or letting go was tried twice already."""
        if holding is None or intent.family in ("lift", "unstack"):
            return None
        if sum(1 for h in ctx.history if is_release(h.skill)) >= 2:
            return None
        took = next(
            (
                h.skill
                for h in reversed(ctx.history)
                if h.skill.target_object == holding
                and h.skill.gripper_policy.mode in ("close_when_near", "close_when_far")
            ),
            None,
        )
        return None if took is None else release(took, ctx.robot)


def _turned_deg(history: Sequence[HistoryEntry], intent: Intent) -> float | None:
    """How far this trial's executed rotations of the intent's target were commanded to turn
    it (deg, + = left), or None if none ran: a square block's box cannot show a turn past 45°
    (`goals.yaw_turn_rad`), so the goal check compares the reading with what was commanded."""
    if intent.family != "rotate":
        return None
    turns = [
        turn_commanded_deg(h.skill)
        for h in history
        if h.skill.target_object == intent.target and h.status in ("completed", "terminated")
    ]
    return sum(turns) if turns else None


@dataclass
class OfflineMonitor:
    """Rule-based monitoring agent with a seeded skill-space search."""

    seed: int = 0
    rng: random.Random = field(init=False)

    def __post_init__(self) -> None:
        self.rng = random.Random(self.seed)

    def evaluate(self, ctx: MonitorContext) -> Verdict:
        try:
            intent = ground(ctx.instruction, ctx.graph_before)
        except GroundingError:
            intent = None
        skill, rep = ctx.skill, ctx.report
        ok, seen = step_succeeded(skill, ctx.graph_before, ctx.graph_after, intent)
        if rep.status in ("refused", "precondition_failed", "controller_error", "safety_stop"):
            ok = False
        done = intent is not None and goal_reached(intent, ctx.graph_after, ctx.graph_before)
        if ok:
            return Verdict(
                outcome="success",
                feedback=f"{skill.name}: {seen}.",
                # letting go is no skill worth keeping; a slide-out fits one place only
                remember=not is_release(skill) and not is_slide_out(skill),
                task_complete=done,
            )
        why = self._diagnose(ctx, seen)
        refined = self._refine(ctx, why)
        fails = 1 + sum(1 for h in reversed(ctx.history) if h.outcome == "failure")
        # after repeated failures a fresh scene helps only if they disturbed it: failures
        # that left the target where it was would meet the same scene again, and a run that
        # allows no reset (a chain's subtask) would end for nothing
        reset = ctx.reset_allowed and (
            self._ruined(ctx) or (fails >= RESET_AFTER and _disturbed(ctx))
        )
        return Verdict(outcome="failure", feedback=why, refined=refined, reset=reset)

    # ------------------------------------------------------------------ diagnosis
    def _diagnose(self, ctx: MonitorContext, seen: str) -> str:
        rep, tel, t = ctx.report, ctx.report.telemetry, ctx.skill.target_object
        if rep.status in ("refused", "precondition_failed"):
            return f"not executed ({rep.status}): {rep.reason}"
        if rep.status == "safety_stop":
            why = f"safety stop: {rep.reason}; the approach collides or pushes too hard"
            if _hit_descending(ctx.skill, tel):
                why += f"; it hit something {DESCENT_HIT}"
            return why
        if rep.status == "controller_error":
            return f"the controller failed: {rep.reason}"
        parts = [seen]
        if tel is not None:
            if rep.status == "timeout":
                parts.append(
                    f"blocked: waypoint {tel.waypoints_reached + 1} of "
                    f"{tel.waypoints_total} was never reached"
                )
            closes = [e for e in tel.gripper_events if e.closed]
            if step_kind(ctx.skill) == "pick" and not closes:
                parts.append("no contact: the gripper never came near the grasp point")
            elif step_kind(ctx.skill) == "pick" and not tel.gripper_holding_at_end:
                parts.append("slipped or no seal: the gripper closed but holds nothing")
            if (
                tel.target_displacement_m is not None
                and tel.target_displacement_m < 0.01
                and step_kind(ctx.skill) == "act"
            ):
                parts.append(f"the {t} did not move: not far enough or wrong direction")
        return "; ".join(parts)

    def _ruined(self, ctx: MonitorContext) -> bool:
        """The scene hinders learning: the target is gone, beyond the arm's reach (a pick or
        a push refused for its workspace: no grasp of it can help), or fell off its support."""
        t = ctx.skill.target_object
        node = ctx.graph_after.node(t)
        if node is None:
            return True
        if (
            ctx.report.status == "refused"
            and step_kind(ctx.skill) in ("pick", "act")
            and any(e.kind == "workspace" for e in ctx.report.safety_events)
        ):
            return True
        before = ctx.graph_before.node(t)
        if before is not None:
            moved = float(np.linalg.norm(np.subtract(node.centroid_m, before.centroid_m)))
            tipped = abs(node.extents_m[2] - before.extents_m[2]) > 0.25 * before.extents_m[2]
            if step_kind(ctx.skill) == "pick" and (tipped or moved > 0.05):
                return True  # knocked over or away: start this trial's scene again
        held = ctx.graph_after.holds(Relation(subject="robot", predicate="gripping", object=t))
        was_resting = any(
            r.subject == t and r.predicate in ("on_top_of", "inside")
            for r in ctx.graph_before.relations
        )
        rests = any(
            r.subject == t and r.predicate in ("on_top_of", "inside")
            for r in ctx.graph_after.relations
        )
        return was_resting and not rests and not held

    # ------------------------------------------------------------------ search
    def _refine(self, ctx: MonitorContext, why: str) -> Skill | None:
        """The next untried variant: change what the diagnosis points at. The stronger half
        of the variants comes in a fixed order, the weaker half in an order drawn from the
        monitor's seeded generator: the same seed and history give the same search."""
        skill = ctx.skill
        if ctx.report.status in ("refused", "precondition_failed") and "gripping" in why:
            return None  # the planner must pick the object first
        if _failed_on_the_way(ctx):
            # the arm is moved home next: the same skill from there first, before changing it
            return skill.model_copy(update={"name": f"{skill.name.split('__')[0]}__from_home"})
        tried = {h.skill.model_dump_json(exclude={"provenance", "name"}) for h in ctx.history} | {
            skill.model_dump_json(exclude={"provenance", "name"})
        }
        for variant in self._variants(skill, ctx.graph_after, why):
            key = variant.model_dump_json(exclude={"provenance", "name"})
            if key not in tried:
                return variant
        return None

    def _variants(self, skill: Skill, graph: SceneGraph, why: str) -> list[Skill]:
        doc = skill.model_dump(mode="json")
        node = graph.node(skill.target_object)
        out: list[Skill] = []
        kind = step_kind(skill)

        def variant(label: str, change: dict) -> None:
            d = {**doc, **change}
            d["name"] = f"{skill.name.split('__')[0]}__{label}"
            d["provenance"] = {
                **doc["provenance"],
                "created_by": "offline-monitor",
                "parent": skill.name,
            }
            with contextlib.suppress(ValueError):  # a variant outside the schema is skipped
                out.append(Skill.model_validate(d))

        if kind == "pick":
            out.extend(family_variants(skill, graph, why))
        cand = doc["grasp_pose"]["candidate"]
        open_top = node is not None and any("open top" in g.reason for g in node.grasps)
        others = [g.name for g in (node.grasps if node else ()) if g.name != cand and g.score > 0]
        if kind == "pick" and cand != "top" and _kinematic(why):
            # a side the arm cannot reach level (a joint at its limit or speed near the base):
            # the side facing the robot, or one face further round, approached pitched down
            for turn, pitch in FACING_TRIES:
                name = f"facing{turn:+d}/45" if turn else "facing/45"
                variant(
                    f"{name.replace('/', '_')}_pitch{pitch:g}",
                    {"grasp_pose": {"candidate": name, "offset_m": [0, 0, 0], "pitch_deg": pitch}},
                )
        if kind == "pick" and open_top and cand != "top" and "collides" in why:
            depth = float(node.extents_m[2]) if node is not None else 0.08
            variant(
                "inside",
                {
                    "grasp_pose": {"candidate": "top", "offset_m": [0, 0, 0.97 * depth]},
                    "controller": _with_approach(doc, depth + 0.08),
                },
            )
        if kind == "pick" and open_top and cand == "top":
            depth = float(node.extents_m[2]) if node is not None else 0.08
            for frac in (0.97, 0.6):
                variant(
                    f"inside_{frac:g}",
                    {
                        "grasp_pose": {"candidate": "top", "offset_m": [0, 0, frac * depth]},
                        "controller": _with_approach(doc, depth + 0.08),
                    },
                )
        if kind in ("pick", "act") and (
            "no contact" in why or "blocked" in why or "collides" in why or "no seal" in why
        ):
            for name in others:
                variant(f"grasp_{name}", {"grasp_pose": {"candidate": name, "offset_m": [0, 0, 0]}})
            if open_top and cand != "top" and kind == "pick":
                depth = float(node.extents_m[2]) if node is not None else 0.08
                variant(
                    "inside",
                    {
                        "grasp_pose": {"candidate": "top", "offset_m": [0, 0, 0.97 * depth]},
                        "controller": _with_approach(doc, depth + 0.08),
                    },
                )
        if kind == "pick":
            off = list(doc["grasp_pose"]["offset_m"])
            for dz in (0.005, 0.012, -0.004, -0.015):  # deeper, or shallower for a low object
                variant(
                    f"depth_{off[2] + dz:+.3f}",
                    {"grasp_pose": {"candidate": cand, "offset_m": [off[0], off[1], off[2] + dz]}},
                )
            for dy in (0.02, -0.02):
                variant(
                    f"height_{dy:+.2f}",
                    {"grasp_pose": {"candidate": cand, "offset_m": [off[0], off[1] + dy, off[2]]}},
                )
        if kind == "act":
            for scale in (1.5, -1.0, 2.0):
                variant(f"reach_x{scale:g}", {"controller": _scaled_motion(doc, scale)})
        if kind == "place":  # a release point it can get to: before a slower descent
            out.extend(place_variants(skill, graph, why))
        if "collides" in why or "slipped" in why:
            hp = dict(doc["controller"]["hyperparameters"])
            hp["max_speed_m_s"] = round(max(0.05, 0.6 * hp.get("max_speed_m_s", 0.25)), 3)
            variant("slower", {"controller": {**doc["controller"], "hyperparameters": hp}})
        if kind == "place":
            for dz in (0.03, -0.02, 0.06):
                variant(f"drop_{dz:+.2f}", {"controller": _shift_place(doc, dz)})
        strong, weak = out[: len(out) // 2], out[len(out) // 2 :]
        self.rng.shuffle(weak)  # seeded variety among the weaker options, in place
        return strong + weak


def _hit_descending(skill: Skill, tel: Telemetry | None) -> bool:
    """A place stopped after its approach over the destination, on its way down to the
    release point (its last waypoint at an object): what it hit hangs over that point."""
    if tel is None or step_kind(skill) != "place":
        return False
    wps = skill.controller.inputs.waypoints
    at = [i for i, w in enumerate(wps) if w.reference == "object"]
    return len(at) >= 2 and tel.waypoints_reached == at[-1]


def _failed_on_the_way(ctx: MonitorContext) -> bool:
    """The skill started where the last one ended, not at home, and was stopped (a collision
    or a stall) before its first waypoint: the path from that start is the suspect."""
    tel = ctx.report.telemetry
    return (
        not ctx.started_at_home
        and ctx.report.status in ("safety_stop", "timeout")
        and tel is not None
        and tel.waypoints_reached == 0
    )


DISTURBED_M = 0.01  # beyond perception's noise: a failed step moved its target this far


def _disturbed(ctx: MonitorContext) -> bool:
    """Whether the failed step moved its target (m, `DISTURBED_M`) or lost sight of it."""
    t = ctx.skill.target_object
    a, b = ctx.graph_before.node(t), ctx.graph_after.node(t)
    if a is None or b is None:
        return True
    return float(np.linalg.norm(np.subtract(b.centroid_m, a.centroid_m))) > DISTURBED_M


# what the grasp candidates say when the gripper itself cannot take a face (scene/grasps.py)
_GRIPPER_LIMITS = (
    "wider than the gripper opens",
    "narrower than the suction cup needs",
    "nothing flat enough to seal on",
    "cannot pinch its wall",
)
CLEARLY_M = 0.01  # beyond perception's size error: wider than the fingers open by this


def ungraspable(graph: SceneGraph, target: str) -> str | None:
    """Why this gripper cannot take `target` at all, or None: every candidate is infeasible
    for the gripper's own size (wider than the fingers open, no face the suction cup fits on)
    and it has no open top to reach into. Reach and clearance are not counted: the arm may
    get there from another start."""
    node = graph.node(target)
    if node is None or not node.grasps or any(g.score > 0 for g in node.grasps):
        return None
    if any("open top" in g.reason for g in node.grasps):
        return None  # an inside grasp may still take it
    limits = [g for g in node.grasps if any(k in g.reason for k in _GRIPPER_LIMITS)]
    if len(limits) < len(node.grasps):
        return None
    # perception's box is conservative by a few mm (a mug measured 8.1 cm is taken by fingers
    # that open 8.5): give up only when every face is clearly out of the gripper's range
    fingers = graph.robot is not None and graph.robot.gripper == "parallel"
    across = [g.width_m for g in limits if g.name != "rim"]  # a rim's width is its wall's
    if fingers and across and min(across) < PARALLEL_OPENING_M + CLEARLY_M:
        return None
    gripper = graph.robot.gripper if graph.robot is not None else "this"
    reasons = "; ".join(sorted({f"{g.name}: {g.reason}" for g in limits}))
    return f"the {node.caption or target} cannot be grasped by the {gripper} gripper ({reasons})"


def _kinematic(why: str) -> bool:
    """The diagnosis says the arm could not get there: blocked, never near, or stopped for a
    joint's speed or limit (not for pushing too hard on something)."""
    return "blocked" in why or "no contact" in why or "joint" in why


def _with_approach(doc: dict, back_m: float) -> dict:
    c = {**doc["controller"], "inputs": dict(doc["controller"]["inputs"])}
    wps = [dict(w) for w in c["inputs"]["waypoints"]]
    if wps and wps[0].get("reference") == "grasp":
        wps[0]["offset_m"] = [0, 0, -back_m]
    if len(wps) > 1 and wps[1].get("reference") == "grasp":
        wps[1]["offset_m"] = [0, 0, 0]
    c["inputs"]["waypoints"] = wps
    return c


def _scaled_motion(doc: dict, scale: float) -> dict:
    c = {**doc["controller"], "inputs": dict(doc["controller"]["inputs"])}
    wps = []
    for w in c["inputs"]["waypoints"]:
        w = dict(w)
        if w.get("reference") == "previous" and w.get("frame") in ("articulation", "world"):
            off = w["offset_m"]
            if abs(off[0]) > 0.03 or abs(off[1]) > 0.03:
                w["offset_m"] = [off[0] * scale, off[1] * scale, off[2]]
        wps.append(w)
    c["inputs"]["waypoints"] = wps
    return c


def _shift_place(doc: dict, dz: float) -> dict:
    c = {**doc["controller"], "inputs": dict(doc["controller"]["inputs"])}
    wps = [dict(w) for w in c["inputs"]["waypoints"]]
    idx = [i for i, w in enumerate(wps) if w.get("reference") == "object"]
    if idx:
        w = wps[idx[-1]]
        off = list(w["offset_m"])
        w["offset_m"] = [off[0], off[1], off[2] + dz]
    c["inputs"]["waypoints"] = wps
    return c
