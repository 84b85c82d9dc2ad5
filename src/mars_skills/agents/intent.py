"""Ground a natural-language instruction in the scene graph: what to do, to which objects.

A small rule-based reader (no language model): it normalises words (synonyms, plurals, polite
filler), finds the action family from verbs and state words, and resolves object mentions
against the graph's nodes by name, label, caption and colour. It is the offline planner's
front end; a language-model planner does its own grounding.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Literal

from mars_skills.scene.graph import ObjectNode, SceneGraph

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

_SYNONYMS = {
    "mug": "cup",
    "glass": "cup",
    "beaker": "cup",
    "bin": "basket",
    "crate": "basket",
    "hamper": "basket",
    "cube": "cube",
    "brick": "block",
    "blocks": "block",
    "cubes": "cube",
    "sliding": "slider",
    "slide": "slider",
    "cabinet": "slider",
    "lamp": "lightbulb",
    "bulb": "lightbulb",
    "light-bulb": "lightbulb",
    "lever": "switch",
    "toggle": "switch",
    "led": "led",
    "diode": "led",
    "tray": "drawer",
    "target": "pad",
    "mat": "pad",
    "square": "pad",
    "marker": "pad",
    "magenta": "pink",
    "purple": "pink",
    "crimson": "red",
    "navy": "blue",
    "anticlockwise": "left",
    "counterclockwise": "left",
    "clockwise": "right",
}
_FILLER = {
    "please",
    "could",
    "would",
    "you",
    "can",
    "kindly",
    "the",
    "a",
    "an",
    "robot",
    "now",
    "for",
    "me",
    "thanks",
    "thank",
    "go",
    "ahead",
    "and",
    "then",
    "it",
    "that",
    "this",
    "of",
    "to",
    "up",
    "i",
    "want",
    "need",
    "like",
    "let's",
    "lets",
    "us",
}
_OPEN = {"open", "pull", "extend"}
_CLOSE = {"close", "shut", "push_in"}
_LIFT = {"lift", "raise", "pick", "grab", "grasp", "take", "hold", "elevate"}
_PLACE = {
    "put",
    "place",
    "drop",
    "move",
    "transfer",
    "set",
    "bring",
    "deposit",
    "insert",
    "store",
    "load",
}
_PUSH = {"push", "shove", "nudge", "slide", "sweep", "shift"}
_ROTATE = {"rotate", "turn", "twist", "spin"}
_PRESS = {"press", "push_button", "hit", "tap", "click"}
_INTO = {"in", "into", "inside", "within"}
_ONTO = {"on", "onto", "atop", "over", "upon"}


@dataclass(frozen=True)
class Intent:
    """family, the target node id, an optional destination node id, a direction word."""

    family: Family
    target: str
    destination: str | None = None
    direction: Direction = ""
    text: str = ""


class GroundingError(ValueError):
    """The instruction names nothing in the scene, or no action we know; says which."""


def words(text: str) -> list[str]:
    """Lower-case tokens with synonyms applied and polite filler removed."""
    text = text.lower().replace("push in", "push_in").replace("light bulb", "lightbulb")
    text = text.replace("sliding door", "slider").replace("push the button", "push_button")
    tokens = re.findall(r"[a-z_\-']+", text)
    out = []
    for t in tokens:
        t = _SYNONYMS.get(t, t)
        if t.endswith("s") and len(t) > 3 and t[:-1] in ("block", "cup", "drawer", "button"):
            t = t[:-1]
        if t not in _FILLER:
            out.append(t)
    return out


def _node_words(n: ObjectNode) -> set[str]:
    return set(words(f"{n.id.replace('_', ' ')} {n.label} {n.caption}"))


def _mentions(ws: list[str], graph: SceneGraph) -> list[tuple[int, ObjectNode]]:
    """Nodes mentioned, in order of first mention: (word index, node). A mention is a noun
    (label word) optionally with a colour/size word before it."""
    found: list[tuple[int, ObjectNode]] = []
    nouns = {
        "cup",
        "basket",
        "cube",
        "block",
        "drawer",
        "slider",
        "button",
        "switch",
        "led",
        "lightbulb",
        "pad",
        "box",
        "table",
        "shelf",
        "handle",
        "door",
    }
    for i, w in enumerate(ws):
        if w not in nouns:
            continue
        adjectives = set(ws[max(0, i - 3) : i])
        best, best_score = None, 0
        for n in graph.nodes:
            nw = _node_words(n)
            if (
                w not in nw
                and not (w == "box" and "concave" in nw)
                and not (w == "door" and n.id == "slider")
            ):
                continue
            score = 1 + len(adjectives & nw) * 2 - (n.id.endswith("handle") and w != "handle")
            if score > best_score:
                best, best_score = n, score
        if best is not None and all(best.id != f.id for _, f in found):
            found.append((i, best))
    return found


def ground(instruction: str, graph: SceneGraph) -> Intent:
    """The intent of `instruction` in `graph`; GroundingError names what is missing."""
    ws = words(instruction)
    if not ws:
        raise GroundingError("the instruction is empty")
    ment = _mentions(ws, graph)
    ids = [n.id for _, n in ment]
    has = set(ws)
    direction: Direction = ""
    if "left" in has:
        direction = "left"
    elif "right" in has:
        direction = "right"

    def first(*kinds: str) -> str | None:
        return next((i for i in ids if any(k in i for k in kinds)), None)

    light = first("led", "lightbulb")
    if light or "switch" in has or "button" in has or "light" in has:
        state: Direction = "off" if has & {"off", "deactivate", "disable", "dark"} else "on"
        if "button" in has or light == "led" or (light is None and "green" in has):
            return Intent("press_button", "button", direction=state, text=instruction)
        if light == "lightbulb" or "switch" in has or "yellow" in has or "light" in has:
            return Intent("switch_light", "switch", direction=state, text=instruction)
    # a place needs somewhere to put things; "move the door right" moves a part, not an object
    placing = bool(has & _PLACE) and (len(ids) >= 2 or bool(has & (_INTO | _ONTO)))
    if first("drawer") and not placing and not (has & _LIFT):
        if has & _CLOSE or ("push" in has and not direction):
            return Intent("close_drawer", "drawer_handle", text=instruction)
        if has & _OPEN:
            return Intent("open_drawer", "drawer_handle", text=instruction)
    if first("slider") and not placing and not (has & _LIFT):
        if direction:
            return Intent("slide_door", "slider_handle", direction=direction, text=instruction)
        if has & _OPEN or has & _CLOSE:
            raise GroundingError("say which way to move the sliding door: left or right")
    movable = [
        n.id
        for _, n in ment
        if n.id not in {"table", "desk", "shelf", "basket", "pad", "drawer", "slider", "pedestal"}
    ]
    if "unstack" in has or ("stack" not in has and has & {"separate", "split"}):
        return Intent("unstack", movable[0] if movable else "", text=instruction)
    if "stack" in has:
        if len(movable) >= 2:
            return Intent("stack", movable[0], destination=movable[1], text=instruction)
        raise GroundingError(
            "name the two blocks to stack (e.g. 'stack the red block on the blue block')"
        )
    if not movable:
        seen = ", ".join(sorted(n.id for n in graph.nodes)) or "nothing"
        raise GroundingError(f"the instruction names no object in the scene; the scene has: {seen}")
    target = movable[0]
    if has & _ROTATE and not (has & _PLACE):
        return Intent("rotate", target, direction=direction or "left", text=instruction)
    if has & _PUSH and direction and not (has & (_INTO | _ONTO)):
        return Intent("push", target, direction=direction, text=instruction)
    if (has & _PLACE or has & _INTO or has & _ONTO) and len(ids) >= 2:
        dest = next((i for i in ids if i != target), None)
        if dest is not None:
            return Intent("place", target, destination=dest, text=instruction)
    if has & _LIFT or has & _PLACE:
        return Intent("lift", target, text=instruction)
    raise GroundingError(
        f"no action recognised in {instruction!r}; try e.g. 'put the cup in "
        "the basket', 'open the drawer', 'push the red block left'"
    )
