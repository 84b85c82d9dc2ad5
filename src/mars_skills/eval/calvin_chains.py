"""CALVIN's LH-MTLC evaluation chains, re-implemented from the generator's rules.

The generator works on a symbolic state (two lights, the door, the drawer, where each block
is, whether one is held; reference: calvin.md §2.2). Each task is a list of mutually exclusive
branches, a condition and an effect. A chain of five tasks is valid when every task matches
exactly one branch in the state the previous tasks left and the five come from five different
categories. The 1000 chains are drawn from the 192 start states (§2.3): `array_split` of the
chain count over the states, numpy seeded with the state's index, five distinct tasks drawn
uniformly until the chain is valid, then the (state, chain) pairs shuffled with numpy seed 0.

Then a start state becomes a physical scene (§2.4): door and drawer joint values, lights, and
the blocks in two table slots or the two cabinet compartments, with the slot order and the
blocks' yaws drawn from a numpy seed equal to the FNV-1 32-bit hash of `str(state.values())`,
so every chain from one symbolic state starts from the same scene. Pure Python and numpy.

Drawing the 1000 chains takes minutes (the generator rejects millions of draws), so they ship
with the package, drawn once by `generate(1000)`: `data/calvin_chains_1000.json`, which
`chains()` reads (`write_chains_file` rewrites it; a test checks the two agree).
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np

Value = int | str
State = dict[str, Value]
Branch = tuple[Mapping[str, Value | tuple[str, ...]], Mapping[str, Value]]

BLOCKS = ("red_block", "blue_block", "pink_block")
CHAIN_LENGTH = 5

_COLOURS = ("red", "blue", "pink")

# The generator's task order, which `np.random.choice` draws from (lifts grouped by colour,
# stack/unstack before the lights), with each task's category (calvin.md §1.3): a chain never
# holds two tasks of one category.
CATEGORIES: dict[str, int] = {
    **{f"rotate_{c}_block_{d}": 1 for c in _COLOURS for d in ("right", "left")},
    **{f"push_{c}_block_{d}": 1 for c in _COLOURS for d in ("right", "left")},
    "move_slider_left": 2,
    "move_slider_right": 2,
    "open_drawer": 3,
    "close_drawer": 3,
    **{
        f"lift_{c}_block_{source}": category
        for c in _COLOURS
        for source, category in (("table", 4), ("slider", 5), ("drawer", 6))
    },
    "place_in_slider": 7,
    "place_in_drawer": 7,
    "stack_block": 10,
    "unstack_block": 11,
    "turn_on_lightbulb": 8,
    "turn_off_lightbulb": 8,
    "turn_on_led": 8,
    "turn_off_led": 8,
    "push_into_drawer": 9,
}


def _branches(task: str) -> list[Branch]:
    """The condition → effect branches of one task (calvin.md §2.2)."""
    words = task.split("_")
    free = {"grasped": 0}
    if words[0] in ("rotate", "push") and words[1] != "into":
        block = f"{words[1]}_block"
        return [({block: "table", **free}, {block: "table"})]
    if task.startswith("move_slider_"):
        side = words[2]
        other = "right" if side == "left" else "left"
        return [({"slider": other, **free}, {"slider": side})]
    if task in ("open_drawer", "close_drawer"):
        before, after = ("closed", "open") if task == "open_drawer" else ("open", "closed")
        return [({"drawer": before, **free}, {"drawer": after})]
    if words[0] == "lift":
        block, source = f"{words[1]}_block", words[3]
        take: dict[str, Value] = {block: "grasped", "grasped": 1}
        if source == "table":
            return [({block: "table", **free}, take)]
        if source == "slider":
            return [
                ({block: "slider_left", "slider": "right", **free}, take),
                ({block: "slider_right", "slider": "left", **free}, take),
            ]
        return [({block: "drawer", "drawer": "open", **free}, take)]
    if task == "place_in_slider":
        # As written in the generator: the block lands on the side the door is at (§2.2 note).
        return [
            (
                {block: "grasped", "slider": side, "grasped": 1},
                {block: f"slider_{side}", "grasped": 0},
            )
            for block in BLOCKS
            for side in ("right", "left")
        ]
    if task == "place_in_drawer":
        return [
            ({block: "grasped", "drawer": "open", "grasped": 1}, {block: "drawer", "grasped": 0})
            for block in BLOCKS
        ]
    if task == "stack_block":
        return [
            (
                {top: "grasped", bottom: "table", "grasped": 1},
                {top: "stacked_top", bottom: "stacked_bottom", "grasped": 0},
            )
            for top, bottom in itertools.permutations(BLOCKS, 2)
        ]
    if task == "unstack_block":
        return [
            (
                {top: "stacked_top", bottom: "stacked_bottom", **free},
                {top: "table", bottom: "table"},
            )
            for top, bottom in itertools.permutations(BLOCKS, 2)
        ]
    if task.startswith("turn_"):
        light = words[2]
        was, now = (0, 1) if words[1] == "on" else (1, 0)
        return [({light: was, **free}, {light: now})]
    if task == "push_into_drawer":
        cabinet = ("slider_right", "slider_left")
        return [
            (
                {
                    block: "table",
                    **{other: cabinet for other in BLOCKS if other != block},
                    "drawer": "open",
                    **free,
                },
                {block: "drawer", "grasped": 0},
            )
            for block in BLOCKS
        ]
    raise KeyError(f"unknown CALVIN task {task!r}")


TASKS: dict[str, list[Branch]] = {task: _branches(task) for task in CATEGORIES}


def _matches(state: Mapping[str, Value], condition: Mapping[str, Value | tuple[str, ...]]) -> bool:
    return all(
        state[key] in want if isinstance(want, tuple) else state[key] == want
        for key, want in condition.items()
    )


def next_states(state: Mapping[str, Value], task: str) -> list[State]:
    """The states `task` can lead to from `state`: one per branch whose condition holds."""
    return [{**state, **effect} for condition, effect in TASKS[task] if _matches(state, condition)]


def valid_chain(state: Mapping[str, Value], chain: tuple[str, ...]) -> bool:
    """Every task matches exactly one branch in turn, and no two share a category."""
    if len({CATEGORIES[task] for task in chain}) != len(chain):
        return False
    current: Mapping[str, Value] = state
    for task in chain:
        after = next_states(current, task)
        if len(after) != 1:
            return False
        current = after[0]
    return True


def initial_states() -> list[State]:
    """The 192 start states: 1 or 2 blocks on the table, at most one per cabinet side."""
    values: dict[str, list[Value]] = {
        "led": [0, 1],
        "lightbulb": [0, 1],
        "slider": ["right", "left"],
        "drawer": ["closed", "open"],
        "red_block": ["table", "slider_right", "slider_left"],
        "blue_block": ["table", "slider_right", "slider_left"],
        "pink_block": ["table", "slider_right", "slider_left"],
        "grasped": [0],
    }
    states = []
    for combo in itertools.product(*values.values()):
        places = list(combo)
        if places.count("table") in (1, 2) and all(
            places.count(side) < 2 for side in ("slider_right", "slider_left")
        ):
            states.append(dict(zip(values, combo, strict=True)))
    return states


def _chains_for_state(state: State, count: int, index: int) -> list[tuple[str, ...]]:
    rng = np.random.RandomState(index)
    names = list(TASKS)
    chains: list[tuple[str, ...]] = []
    while len(chains) < count:
        # what `rng.choice(names, 5, replace=False)` draws (legacy numpy: a permutation's
        # first five), without building a string array per draw
        chain = tuple(names[i] for i in rng.permutation(len(names))[:CHAIN_LENGTH])
        if valid_chain(state, chain):
            chains.append(chain)
    return chains


@dataclass(frozen=True)
class Chain:
    """One evaluation chain: its start state (index into `initial_states()`) and five tasks."""

    state_index: int
    state: Mapping[str, Value]
    tasks: tuple[str, ...]


def generate(count: int) -> tuple[Chain, ...]:
    """Draw `count` chains with CALVIN's generator (minutes for 1000; `chains` reads them)."""
    states = initial_states()
    per_state = [len(part) for part in np.array_split(np.arange(count), len(states))]
    pairs = [
        Chain(index, state, chain)
        for index, (state, n) in enumerate(zip(states, per_state, strict=True))
        for chain in _chains_for_state(state, n, index)
    ]
    order = list(range(len(pairs)))
    np.random.RandomState(0).shuffle(order)
    return tuple(pairs[i] for i in order)


SHIPPED_COUNT = 1000
_SCHEMA_VERSION = 1
_KIND = "calvin_chains"


def chains_file() -> Path:
    """The shipped file of the generator's 1000 chains (package data)."""
    return Path(str(resources.files("mars_skills.eval") / "data" / "calvin_chains_1000.json"))


def chains_document(drawn: Sequence[Chain]) -> str:
    """The JSON text of `drawn`: one chain a line, [start state index, [five tasks]]."""
    lines = ",\n".join(json.dumps([c.state_index, list(c.tasks)]) for c in drawn)
    head = json.dumps({"schema_version": _SCHEMA_VERSION, "kind": _KIND, "count": len(drawn)})
    return head[:-1] + ', "chains": [\n' + lines + "\n]}\n"


def write_chains_file(path: Path | None = None) -> Path:
    """Draw the 1000 chains again (`generate`) and write them to `path` (default: the
    shipped file)."""
    path = path or chains_file()
    tmp = path.with_suffix(".tmp")
    tmp.write_text(chains_document(generate(SHIPPED_COUNT)), encoding="utf-8")
    tmp.replace(path)
    return path


def load_chains(text: str) -> tuple[Chain, ...]:
    """The chains of a `chains_document` text (start states from `initial_states()`)."""
    doc: dict[str, Any] = json.loads(text)
    if doc.get("kind") != _KIND or doc.get("schema_version") != _SCHEMA_VERSION:
        raise ValueError(f"not a {_KIND} document of schema version {_SCHEMA_VERSION}")
    states = initial_states()
    out = tuple(Chain(int(i), states[int(i)], tuple(tasks)) for i, tasks in doc["chains"])
    if len(out) != doc["count"]:
        raise ValueError(f"expected {doc['count']} chains, found {len(out)}")
    return out


@cache
def _chains(count: int) -> tuple[Chain, ...]:
    if count == SHIPPED_COUNT:
        return load_chains(chains_file().read_text(encoding="utf-8"))
    return generate(count)


def chains(count: int = 1000) -> tuple[Chain, ...]:
    """CALVIN's `count` evaluation chains, in CALVIN's order (cached): the shipped file for
    1000, else drawn by `generate` (minutes)."""
    return _chains(count)


# ---------------------------------------------------------------------------------------------
# The physical start scene of a symbolic state (calvin.md §2.4, CALVIN scene-D coordinates).

BlockPlace = Literal["table_0", "table_1", "slider_left", "slider_right"]
SLIDER_LEFT_JOINT_M = 0.28
DRAWER_OPEN_M = 0.22
SWITCH_ON_M = 0.088
_YAW_RANGE_RAD = (np.pi / 2 - np.pi / 8, np.pi / 2 + np.pi / 8)


def fnv1_32(text: str) -> int:
    """The 32-bit FNV-1 hash of `text`'s UTF-8 bytes (multiply, then xor)."""
    value = 0x811C9DC5
    for byte in text.encode():
        value = ((value * 0x01000193) & 0xFFFFFFFF) ^ byte
    return value


@dataclass(frozen=True)
class StartScene:
    """A symbolic start state made physical: joint values (m), lights, blocks' places and yaws.

    `places` names where each block goes (`table_0`/`table_1` are CALVIN's two table slots in
    the order they have after the seeded shuffle, i.e. `table_0` is the slot the generator
    calls `block_table[0]`); `yaw_rad` is each block's yaw about world z.
    """

    slider_m: float
    drawer_m: float
    switch_m: float
    lightbulb: bool
    led: bool
    places: Mapping[str, BlockPlace]
    yaw_rad: Mapping[str, float]
    slots_swapped: bool


def start_scene(state: Mapping[str, Value]) -> StartScene:
    """CALVIN's reset for `state`: the seeded slot shuffle and yaws, in CALVIN's draw order."""
    rng = np.random.RandomState(fnv1_32(str(dict(state).values())))
    slots = [0, 1]
    rng.shuffle(slots)
    places: dict[str, BlockPlace] = {}
    yaws: dict[str, float] = {}
    for block in BLOCKS:
        where = state[block]
        if where in ("slider_left", "slider_right"):
            places[block] = where  # type: ignore[assignment]
        elif block == "red_block":
            places[block] = "table_0"
        elif block == "blue_block":
            places[block] = "table_1" if state["red_block"] == "table" else "table_0"
        else:
            places[block] = "table_1"
        yaws[block] = float(rng.uniform(*_YAW_RANGE_RAD))
    return StartScene(
        slider_m=SLIDER_LEFT_JOINT_M if state["slider"] == "left" else 0.0,
        drawer_m=DRAWER_OPEN_M if state["drawer"] == "open" else 0.0,
        switch_m=SWITCH_ON_M if state["lightbulb"] == 1 else 0.0,
        lightbulb=state["lightbulb"] == 1,
        led=state["led"] == 1,
        places=places,
        yaw_rad=yaws,
        slots_swapped=slots[0] == 1,
    )
