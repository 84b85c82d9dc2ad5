"""CALVIN's chain generator, re-implemented from its rules: the facts of calvin.md §2.3."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from mars_skills.eval.calvin_chains import (
    CATEGORIES,
    _chains_for_state,
    chains,
    chains_document,
    chains_file,
    fnv1_32,
    generate,
    initial_states,
    load_chains,
    next_states,
    start_scene,
    valid_chain,
)


@pytest.fixture(scope="module")
def generated():
    return chains(1000)


def test_the_34_tasks_are_the_calvin_scenes_tasks():
    from mars_skills.sim.tasks import tasks_for

    assert set(CATEGORIES) == {t.name for t in tasks_for("calvin")}
    assert len(CATEGORIES) == 34


def test_192_initial_states():
    states = initial_states()
    assert len(states) == 192
    assert all(list(s.values()).count("table") in (1, 2) for s in states)


def test_the_facts_of_the_1000_chains(generated):
    assert len(generated) == 1000
    assert len({c.tasks for c in generated}) == 997
    assert {t for c in generated for t in c.tasks} == set(CATEGORIES)
    per_state = Counter(c.state_index for c in generated)
    assert len(per_state) == 192 and set(per_state.values()) == {5, 6}
    on_table = Counter(list(c.state.values()).count("table") for c in generated)
    assert on_table == {2: 501, 1: 499}
    first = Counter(c.tasks[0] for c in generated)
    assert [first[t] for t in ("open_drawer", "move_slider_right", "move_slider_left")] == [
        115,
        87,
        64,
    ]
    assert first["turn_on_led"] == 56
    assert first.most_common(4) == [
        ("open_drawer", 115),
        ("move_slider_right", 87),
        ("move_slider_left", 64),
        ("turn_on_led", 56),
    ]


def test_the_first_chain(generated):
    c = generated[0]
    assert dict(c.state) == {
        "led": 1,
        "lightbulb": 1,
        "slider": "left",
        "drawer": "open",
        "red_block": "slider_left",
        "blue_block": "table",
        "pink_block": "slider_right",
        "grasped": 0,
    }
    assert c.tasks == (
        "rotate_blue_block_right",
        "move_slider_right",
        "lift_red_block_slider",
        "place_in_slider",
        "turn_off_lightbulb",
    )


def test_every_chain_is_valid(generated):
    assert all(valid_chain(c.state, c.tasks) for c in generated)


def test_exactly_one_branch_rule():
    state = dict(initial_states()[0])
    state.update(red_block="grasped", blue_block="table", pink_block="table", grasped=1)
    assert len(next_states(state, "stack_block")) == 2  # two blocks to stack on: ambiguous
    assert not valid_chain(state, ("stack_block",))


def test_fnv1_32_known_values():
    assert fnv1_32("") == 0x811C9DC5
    assert fnv1_32("a") == 0x050C5D7E  # FNV-1 (multiply, then xor), not FNV-1a
    assert fnv1_32("foobar") == 0x31F0B262


def test_start_scene_is_seeded_by_the_state(generated):
    c = generated[0]
    a, b = start_scene(c.state), start_scene(dict(c.state))
    assert a == b
    assert a.slider_m == 0.28 and a.drawer_m == 0.22 and a.lightbulb and a.led
    assert a.places == {
        "red_block": "slider_left",
        "blue_block": "table_0",
        "pink_block": "slider_right",
    }
    assert all(67.5 <= y * 180 / 3.141592653589793 <= 112.5 for y in a.yaw_rad.values())
    swapped = {start_scene(s).slots_swapped for s in initial_states()}
    assert swapped == {True, False}  # the seeded shuffle does swap the table slots


def test_the_shipped_chains_round_trip(generated):
    assert chains_file().is_file()
    assert chains_document(generated) == chains_file().read_text(encoding="utf-8")
    assert load_chains(chains_document(generated[:7])) == generated[:7]


def test_the_shipped_chains_are_the_generators_for_some_states(generated):
    """The generator's draws for a few start states, found in the shipped file where
    `generate`'s seeded shuffle put them (the whole file: the slow test below)."""
    states = initial_states()
    per_state = [len(p) for p in np.array_split(np.arange(1000), len(states))]
    order = list(range(1000))
    np.random.RandomState(0).shuffle(order)
    in_draw_order = [None] * 1000
    for position, drawn in enumerate(order):
        in_draw_order[drawn] = generated[position]
    starts = np.cumsum([0, *per_state])
    for index in (0, 1, 37, 191):
        want = _chains_for_state(states[index], per_state[index], index)
        got = in_draw_order[starts[index] : starts[index + 1]]
        assert [c.state_index for c in got] == [index] * per_state[index]
        assert [c.tasks for c in got] == want


@pytest.mark.slow  # about 3 min: the whole draw
def test_regenerating_gives_the_shipped_file():
    assert chains_document(generate(1000)) == chains_file().read_text(encoding="utf-8")


def test_the_1000_chains_are_read_not_drawn(monkeypatch, generated):
    """What every process (a spawned worker, a Ray task) gets: the file, with no draw."""
    import mars_skills.eval.calvin_chains as cc

    def no_draw(count: int) -> None:
        raise AssertionError(f"drew {count} chains instead of reading the shipped file")

    monkeypatch.setattr(cc, "generate", no_draw)
    cc._chains.cache_clear()
    try:
        assert chains() == generated
    finally:
        cc._chains.cache_clear()
