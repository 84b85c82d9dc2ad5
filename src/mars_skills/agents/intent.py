"""Ground a natural-language instruction in the scene graph: what to do, to which objects.

A small rule-based reader (no language model), the offline planner's front end. It knows
English, not scenes: every object word is matched against the graph's own vocabulary — node
ids, labels, captions (size and colour words), and the aliases a scene file gives an object —
and what a jointed part *is* comes from its declaration in the graph (its mechanism kind, its
handle, the light it drives), never from its name.

1. Words: lower-case tokens; English variants folded (plurals, "anticlockwise" → left,
   colour and size synonyms); polite filler dropped.
2. Mentions: noun phrases — a run of words after a determiner ("the red block"), or a word
   of the graph's vocabulary — up to a preposition, a direction or a conjunction. Each is
   resolved to the node whose vocabulary covers it best; its head noun (the last word) must
   name the node (its label's noun, id, or an alias), colour and size words must not
   contradict it. A phrase that names nothing gets "I can't find 'X'; the scene has: …",
   with the closest names; one that names a declared object perception does not see gets
   "the X is not visible", and nothing else is acted on instead. A phrase ends at a word
   that is not the scene's and reads as a verb, state, participle, adverb or number after
   its noun ("the drawer open", "the block lying in …", "ninety degrees"). General English
   nouns name by kind, never by class: "object"/"item"/"thing" any movable object, "cube" a
   box-like one (best one with nearly equal sides); "it" with nothing else to move is the
   held object; "the other one" repeats the noun before it. A relative clause ("the block
   that lies in …"), a measure ("a quarter turn", "a bit to the right"), a part of an extent
   ("the top of the stack", "the desk surface") and a colour said after the noun ("the block
   in red") name no object of their own.
3. The action: a named jointed part (or its handle, or the light it drives) with an
   open/close/slide/press/switch verb operates that mechanism; otherwise the verbs and the
   prepositions pick lift, place (the object after "in"/"on" is the destination), push,
   rotate, stack or unstack.

A language-model planner does its own grounding.
"""

from __future__ import annotations

import difflib
import re
from dataclasses import dataclass
from typing import Literal

from mars_skills.agents.phrases import Mention, other_one, part_of, phrases
from mars_skills.agents.reference import (
    covered_surface,
    held_object,
    nearest,
    stack_base,
)
from mars_skills.agents.words import (
    CLOSE,
    COLOURS,
    DOWN,
    FILLER,
    GENERIC_NOUNS,
    LIFT,
    OPEN,
    PLACE,
    PREP_INTO,
    PREP_ONTO,
    PRONOUNS,
    PUSH,
    ROTATE,
    SHAPE_NOUNS,
    SIZES,
    STATES_OFF,
    STATES_ON,
    VERBS,
    fold,
    singular,
    tokens,
)
from mars_skills.scene.graph import ObjectNode, SceneGraph, UnseenObject

Family = Literal[
    "open_drawer",
    "close_drawer",
    "slide_door",
    "press_button",
    "switch_light",
    "lift",
    "place",
    "push",
    "rotate",
    "stack",
    "unstack",
]
Direction = Literal["left", "right", "on", "off", ""]
_CUBIC_RATIO = 1.5  # longest / shortest side of a box that "cube" fits best


@dataclass(frozen=True)
class Intent:
    """family; the node to act on (for a mechanism: its handle, if it has one); an optional
    destination node; a direction word; `part` the jointed part operated (None for free
    objects); `indicator` the light whose state is the goal (None if none)."""

    family: Family
    target: str
    destination: str | None = None
    direction: Direction = ""
    text: str = ""
    part: str | None = None
    indicator: str | None = None
    into: bool = False  # place: inside the destination (else on top of it)


class GroundingError(ValueError):
    """The instruction names nothing in the scene, or no action we know; says which."""


# ---------------------------------------------------------------- the graph's vocabulary
@dataclass(frozen=True)
class _Entry:
    """What can name one object: `nouns` (its label's noun, id words, alias nouns), `words`
    (every word of its id, label, caption and aliases), `phrases` (label and aliases whole)."""

    id: str
    nouns: frozenset[str]
    words: frozenset[str]
    phrases: frozenset[str]
    colours: frozenset[str]
    sizes: frozenset[str]
    seen: bool
    movable: bool = False  # a free object (no joint, not a fixture of the map)
    cubic: bool = False  # its box's sides are nearly equal


def _split(text: str) -> list[str]:
    return [singular(fold(w)) for w in re.findall(r"[a-z0-9]+", text.lower())]


def _entry(
    oid: str,
    label: str,
    caption: str,
    aliases: tuple[str, ...],
    seen: bool,
    kind_nouns: tuple[str, ...] = (),
    movable: bool = False,
    cubic: bool = False,
) -> _Entry:
    id_words, label_words = _split(oid.replace("_", " ")), _split(label)
    alias_words = [_split(a) for a in aliases]
    caption_words = _split(caption)
    everything = set(id_words) | set(label_words) | set(caption_words)
    for a in alias_words:
        everything |= set(a)
    nouns = {w for w in (label_words[-1:] + id_words[-1:]) if w not in COLOURS | SIZES}
    nouns |= {a[-1] for a in alias_words if a} | set(kind_nouns)
    everything |= set(kind_nouns)
    phrases = {" ".join(label_words), " ".join(id_words)} | {" ".join(a) for a in alias_words}
    phrases |= {"".join(label_words), "".join(id_words)}  # "tool box" also matches "toolbox"
    return _Entry(
        oid,
        frozenset(nouns),
        frozenset(everything),
        frozenset(p for p in phrases if p),
        frozenset(everything & COLOURS),
        frozenset(everything & SIZES),
        seen,
        movable,
        cubic,
    )


def _vocabulary(graph: SceneGraph) -> list[_Entry]:
    # what a node is, whatever it is called: a node with a light state is a light
    out = [
        _entry(
            n.id,
            n.label,
            n.caption,
            n.aliases,
            True,
            ("light",) if n.light else (),
            movable=_movable(n),
            cubic=max(n.extents_m) <= _CUBIC_RATIO * max(min(n.extents_m), 1e-6),
        )
        for n in graph.nodes
    ]
    out += [_entry(u.id, u.label, u.caption, u.aliases, False) for u in graph.unseen]
    return out


def _movable(node: ObjectNode) -> bool:
    return (
        node.source != "map"
        and node.articulation is None
        and node.part_of is None
        and node.light is None
    )


def _name_of(graph: SceneGraph, oid: str) -> str:
    node: ObjectNode | UnseenObject | None = graph.node(oid) or next(
        (u for u in graph.unseen if u.id == oid), None
    )
    return node.caption if node is not None and node.caption else oid.replace("_", " ")


# ---------------------------------------------------------------- mentions
def _score(m: Mention, e: _Entry) -> float | None:
    """How well mention `m` names entry `e` (None: it does not)."""
    colours = {w for w in m.words if w in COLOURS}
    sizes = {w for w in m.words if w in SIZES}
    nouns = [w for w in m.words if w not in COLOURS | SIZES]
    if colours and not colours <= e.colours:
        return None
    if sizes and e.sizes and not sizes <= e.sizes:
        return None
    if not nouns:  # "the red one": colour alone
        return 1.0 if colours else None
    head = nouns[-1]
    tail2 = "".join(nouns[-2:]) if len(nouns) >= 2 else None
    phrase = " ".join(nouns)
    if phrase in e.phrases or "".join(nouns) in e.phrases:
        score = 10.0
    elif head in e.nouns or (tail2 is not None and tail2 in e.phrases):
        score = 6.0
    elif head in e.words:
        score = 2.0  # "the drawer" names the drawer better than the drawer's handle
    elif head in SHAPE_NOUNS and e.movable:
        score = 4.0 if e.cubic else 3.0  # "the blue cube": a box-like block
    elif head in GENERIC_NOUNS and e.movable:
        score = 1.5  # "the grasped object": any movable one, the words settle which
    else:
        return None
    score += sum(1.0 for w in nouns[:-1] if w in e.words)
    score -= 0.5 * sum(1.0 for w in nouns[:-1] if w not in e.words)
    return score + len(colours & e.colours) + len(sizes & e.sizes)


def resolve(m: Mention, graph: SceneGraph, vocab: list[_Entry]) -> str:
    """The node id `m` names; GroundingError if it names none, or one perception does not
    see."""
    scored = [(s, e) for e in vocab if (s := _score(m, e)) is not None]
    if not scored:
        said = " ".join(m.words)
        names = sorted({_name_of(graph, e.id) for e in vocab if e.seen})
        words_known = sorted({w for e in vocab for w in e.words})
        close = difflib.get_close_matches(m.words[-1], words_known, n=3, cutoff=0.6)
        maybe = f" (closest: {', '.join(close)})" if close else ""
        raise GroundingError(
            f"I can't find {said!r}; the scene has: {', '.join(names) or 'nothing'}{maybe}"
        )
    best = max(s for s, _ in scored)
    top = sorted((e for s, e in scored if s == best), key=lambda e: (not e.seen, e.id))
    chosen = top[0]
    if not chosen.seen:
        raise GroundingError(
            f"the {_name_of(graph, chosen.id)} is not visible: perception does not see it "
            "now (hidden or out of view), so nothing else is moved instead"
        )
    return chosen.id


# ---------------------------------------------------------------- mechanisms
def _mechanism(graph: SceneGraph, oid: str) -> ObjectNode | None:
    """The jointed part that `oid` is, belongs to (a handle) or drives (a light)."""
    node = graph.node(oid)
    if node is None:
        return None
    if node.articulation is not None:
        return node
    if node.part_of is not None:
        parent = graph.node(node.part_of)
        if parent is not None and parent.articulation is not None:
            return parent
    return next(
        (n for n in graph.nodes if n.articulation is not None and n.articulation.drives == oid),
        None,
    )


def _grip_point(part: ObjectNode) -> str:
    a = part.articulation
    return a.handle if a is not None and a.handle else part.id


def _state(has: set[str], lever: bool = True) -> Direction:
    """on/off asked for: "off" and its kin win over "on" ("switch the lamp off"); with no
    such word, a lever pushed "down" (or "lowered") is off, else on; a button pressed down is
    pressed, whichever way it toggles."""
    if has & STATES_OFF or "out" in has:  # "until the light goes out"
        return "off"
    if has & STATES_ON:
        return "on"
    return "off" if lever and has & DOWN and "up" not in has else "on"


def _said_outside(toks: list[str], mentions: list[Mention]) -> set[str]:
    """The words not inside a noun phrase ("light" in "the light switch" names, it does not
    ask for light)."""
    inside = {k for m in mentions for k in range(m.start, m.end)}
    return {t for k, t in enumerate(toks) if k not in inside}


def _operate(part: ObjectNode, has: set[str], text: str, states: set[str]) -> Intent | None:
    """The intent for operating the jointed `part`, or None if no verb asks for it; `states`
    the words said outside noun phrases, which ask for on or off."""
    a = part.articulation
    assert a is not None
    direction: Direction = "left" if "left" in has else "right" if "right" in has else ""
    grip = _grip_point(part)
    if a.kind in ("push_toggle", "level_toggle"):
        fam: Family = "press_button" if a.kind == "push_toggle" else "switch_light"
        return Intent(
            fam,
            part.id,
            direction=_state(states, lever=a.kind == "level_toggle"),
            text=text,
            part=part.id,
            indicator=a.drives,
        )
    if a.kind == "pull_out":
        if has & CLOSE or ("push" in has and not direction):
            return Intent("close_drawer", grip, text=text, part=part.id)
        if has & OPEN or (has & PUSH and "out" in has):  # "slide out the drawer"
            return Intent("open_drawer", grip, text=text, part=part.id)
        if has & PUSH and not direction and "out" not in has:  # "slide the drawer back in"
            return Intent("close_drawer", grip, text=text, part=part.id)
        return None
    if a.kind == "side_slide":
        if direction:
            return Intent("slide_door", grip, direction=direction, text=text, part=part.id)
        if has & (OPEN | CLOSE | PUSH):
            raise GroundingError(
                f"say which way to move the {part.caption or part.id}: to the left or the right"
            )
        return None
    return None


def candidates(m: Mention, graph: SceneGraph, vocab: list[_Entry]) -> list[str]:
    """Every seen node `m` names as well as its best (`resolve`'s choice first): the choice
    the words leave, for `reference.py` to settle."""
    best = resolve(m, graph, vocab)
    scores = {e.id: s for e in vocab if e.seen and (s := _score(m, e)) is not None}
    return [best] + sorted(i for i, s in scores.items() if s == scores[best] and i != best)


_UNSTACK_WITH = {"off", "remove", "take", "separate", "split", "from", "apart"}


def ground(instruction: str, graph: SceneGraph) -> Intent:
    """The intent of `instruction` in `graph`; GroundingError says what is missing."""
    toks = tokens(instruction)
    content = [t for t in toks if t not in FILLER and t.isalnum()]
    if not content:
        raise GroundingError("the instruction is empty")
    has = set(toks)
    vocab = _vocabulary(graph)
    vocab_words = {w for e in vocab for w in e.words}
    # "the tabletop", "the benchtop": the top of an object the scene names
    toks = [part_of(t, vocab_words) for t in toks]
    mentions, held_ref = phrases(toks, vocab_words)
    mentions = other_one(mentions)
    held = held_object(graph)
    stacking = bool(has & {"stack", "stacked", "pile"})
    into_words = PREP_INTO | PREP_ONTO
    choices = {m: candidates(m, graph, vocab) for m in mentions}
    # the held object, when the words fit it and say so, or it is what a place would move
    # ("put the block in the drawer" while one is held: that one)
    prefer_held = held_ref or stacking or bool(has & PLACE)
    held_entry = next((e for e in vocab if e.id == held), None)
    resolved = [
        (
            m,
            held
            if held is not None
            and _fits(m, held_entry, c, vocab_words)
            and m.prep not in into_words
            and prefer_held
            else c[0],
        )
        for m, c in choices.items()
    ]
    # "another block", "the other block": one the words fit that is not the held one
    resolved = [
        (m, next((c for c in choices[m] if c != held), oid) if "other" in m.words else oid)
        for m, oid in resolved
    ]
    # "stack it", "unstack them": with nothing named, the held object, the stack there is
    if not resolved and not ("unstack" in has or (stacking and held is not None)):
        names = sorted({_name_of(graph, e.id) for e in vocab if e.seen})
        raise GroundingError(
            f"the instruction names no object; the scene has: {', '.join(names) or 'nothing'}"
        )
    direction: Direction = "left" if "left" in has else "right" if "right" in has else ""
    # "put X in Y", or no verb at all ("into the basket with the cup")
    placing = bool(has & (PLACE | {"get"}) or not has & VERBS) and any(
        m.prep in PREP_INTO | PREP_ONTO for m, _ in resolved
    )
    # "push the block into the drawer": a free object moved into something is a place
    # (not when what is pushed is a jointed part: "push the drawer back into the desk")
    moved = [oid for m, oid in resolved if m.prep not in into_words]
    placing = placing or (
        bool(has & PUSH)
        and any(m.prep in PREP_INTO for m, _ in resolved)
        and not direction
        and not (moved and all(_mechanism(graph, oid) is not None for oid in moved))
    )
    all_parts = all(_mechanism(graph, oid) is not None for _, oid in resolved)
    # "pull the block out of the drawer": the object pulled is a free one, so it is lifted
    first, first_oid = resolved[0] if resolved else (None, "")
    pulled_out = (
        first is not None
        and "pull" in has
        and "out" in has
        and first.prep is None
        and _mechanism(graph, first_oid) is None
        and not has & (LIFT | PLACE | PUSH | ROTATE)
    )
    lift_verb = bool(has & LIFT) or pulled_out
    lifting = (bool(has & LIFT) and not (has & (OPEN | CLOSE)) and not all_parts) or pulled_out
    # a jointed part (or its handle, or its light) named with a verb that operates it
    if not placing and not lifting:
        for _, oid in resolved:
            part = _mechanism(graph, oid)
            if part is not None:
                intent = _operate(part, has, instruction, _said_outside(toks, mentions))
                if intent is not None:
                    return intent
    free = [(m, oid) for m, oid in resolved if _mechanism(graph, oid) is None]
    dests = [oid for m, oid in resolved if m.prep in PREP_INTO | PREP_ONTO]
    targets = [oid for m, oid in free if oid not in dests] or [oid for _, oid in free]
    # every object the free phrases could mean ("the blocks": each block)
    fits = [c for m, _ in free if m.prep not in into_words for c in choices[m]]
    nothing_named = not [oid for m, oid in free if oid not in dests]
    if held is not None and nothing_named and (has & PRONOUNS or held_ref):
        targets = [held]  # "put it in the drawer": the held object
        fits = fits or [held]
    # "lift the top block off the other block": taken off a movable object is an unstack
    off_movable = any(
        m.prep in ("off", "from") and (n := graph.node(oid)) is not None and _movable(n)
        for m, oid in free
    )
    if (
        "unstack" in has
        or (stacking and has & _UNSTACK_WITH)
        or (not stacking and has & {"separate", "split"})
        or (off_movable and has & (LIFT | PUSH | {"remove"}))  # "move the top block off it"
        or ("top" in has and has & LIFT and _on_another(graph, fits or targets))
    ):
        return Intent("unstack", _upper(graph, fits or targets) or "", text=instruction)
    if stacking:
        top = held if held is not None and held in fits else (targets[0] if targets else None)
        named = [d for d in dests if d != top] + [t for t in targets if t != top]
        base = named[0] if named else stack_base(graph, fits, top)
        if base is None and not resolved:  # "stack it": on any movable object that has room
            base = stack_base(graph, [n.id for n in graph.nodes if _movable(n)], top)
        if top is not None and base is not None and base != top:
            return Intent("stack", top, destination=base, text=instruction)
        raise GroundingError("name the two objects to stack, e.g. 'stack the red X on the blue X'")
    if not targets:
        raise GroundingError(
            f"nothing to move in {instruction!r}: "
            + ", ".join(_name_of(graph, oid) for _, oid in resolved)
            + " cannot be picked up or operated that way"
        )
    target = targets[0]
    if has & ROTATE and not placing:
        return Intent("rotate", target, direction=direction or "left", text=instruction)
    if has & (PUSH | {"pull"}) and direction and not placing:  # "pull the block left"
        return Intent("push", target, direction=direction, text=instruction)
    if placing or ((has & PLACE) and len(resolved) >= 2):
        others = [d for d in dests if d != target] + [o for _, o in resolved if o != target]
        if others:
            dest = others[0]
            prep = next((m.prep for m, oid in resolved if oid == dest), None)
            into = prep in PREP_INTO or (prep is None and _hollow(graph, dest))
            # "return the block to the drawer": to a container is into it
            into = into or (prep == "to" and (_hollow(graph, dest) or _drawer(graph, dest)))
            mine = next((choices[m] for m, oid in free if oid == target), [target])
            # "the block": the one nearest its goal (the held one if it is held)
            if target != held and held not in mine and len(mine) > 1:
                target = nearest(graph, mine, dest)
            theirs = next((choices[m] for m, oid in resolved if oid == dest), [dest])
            if not into and len(theirs) > 1:  # "on another block": one with a clear top
                dest = stack_base(graph, theirs, target) or dest
            door = _mechanism(graph, dest)
            if door is not None and door.articulation is not None:
                # "in the sliding cabinet": onto the board its door slides over
                board = (
                    covered_surface(graph, door.id)
                    if door.articulation.kind == "side_slide"
                    else None
                )
                if board is not None:
                    dest, into = board, False
                elif door.articulation.kind != "pull_out":
                    dest = door.id
            return Intent("place", target, destination=dest, text=instruction, into=into)
    if lift_verb or has & PLACE:
        return Intent("lift", target, text=instruction)
    raise GroundingError(
        f"no action recognised in {instruction!r}; say e.g. 'put the X in the Y', "
        "'open the X', 'push the X left', 'lift the X'"
    )


def _fits(m: Mention, held: _Entry | None, best: list[str], vocab_words: set[str]) -> bool:
    """Whether the held object is one `m` may mean: among its best names, or a shape noun that
    is no object's name fits it ("put the cube in the drawer" while holding a block that is
    not the most cube-like)."""
    if held is None:
        return False
    head = m.words[-1]
    shape = head in SHAPE_NOUNS and head not in vocab_words
    return held.id in best or (shape and _score(m, held) is not None)


def _drawer(graph: SceneGraph, oid: str) -> bool:
    """Whether `oid` is a part that pulls out (a drawer: things go into it)."""
    part = _mechanism(graph, oid)
    return (
        part is not None and part.articulation is not None and part.articulation.kind == "pull_out"
    )


def _hollow(graph: SceneGraph, oid: str) -> bool:
    """Whether perception sees an open top on `oid` (a container to put things into)."""
    node = graph.node(oid)
    return node is not None and any("open top" in g.reason for g in node.grasps)


def _on_another(graph: SceneGraph, candidates: list[str]) -> bool:
    """Whether one of `candidates` stands on another movable object ("the block on top")."""
    upper = _upper(graph, candidates)
    below = [r.object for r in graph.relations if r.predicate == "on_top_of" and r.subject == upper]
    return any(b is not None and (n := graph.node(b)) is not None and _movable(n) for b in below)


def _upper(graph: SceneGraph, candidates: list[str]) -> str | None:
    """Of `candidates`, one that stands on another movable object of the scene (not on a
    fixture of the map: the table is no stack), to unstack."""
    free = {n.id for n in graph.nodes if _mechanism(graph, n.id) is None and n.source != "map"}
    for r in graph.relations:
        named = not candidates or r.subject in candidates or r.object in candidates
        if r.predicate == "on_top_of" and r.object in free and r.subject in free and named:
            return r.subject
    return candidates[0] if candidates else None
