"""The noun phrases of an instruction's tokens (`words.tokens`), read with the scene's own
vocabulary (`vocab_words`: every word of its objects' names, labels, captions and aliases) and
general English only: where a phrase starts and ends, the preposition before it, and which
words name no object of their own (a relative clause, a measure, a part of an extent, a colour
said after its noun, the hand, a stack). `agents.intent` grounds the phrases on the graph."""

from __future__ import annotations

from dataclasses import dataclass

from mars_skills.agents.reference import HAND_WORDS, HELD_WORDS
from mars_skills.agents.words import (
    BOUNDARY,
    CLAUSE,
    CLAUSE_START,
    COLOURS,
    DETERMINERS,
    FILLER,
    NP_FILLER,
    NUMBERS,
    OTHER,
    PART_WORDS,
    PREP_ONTO,
    PREPS,
    PUSH,
    RELATIVE,
    ROTATE,
    SIZES,
    STATES_AFTER_NOUN,
    STATES_OFF,
    STATES_ON,
    SWITCH,
    VERBS,
    singular,
)

__all__ = ["Mention", "other_one", "part_of", "phrases"]


@dataclass(frozen=True)
class Mention:
    """A noun phrase (`words`, `start` index in the tokens) and the preposition before it."""

    words: tuple[str, ...]
    start: int
    prep: str | None
    end: int = 0  # the index after its last word


def _mentions(toks: list[str], vocab_words: set[str]) -> list[Mention]:
    out: list[Mention] = []
    i = 0
    ended = -1  # where the last noun phrase ended
    carried: str | None = None  # "on the top of X": the preposition goes on to X
    while i < len(toks):
        t = toks[i]
        if t in RELATIVE and i == ended:
            i += 1  # "the block that lies in …": a relative clause, not "that" object
            continue
        after_det = t in DETERMINERS
        verb_here = (i == 0 or toks[i - 1] in CLAUSE_START) and t in STATES_ON | STATES_OFF
        starts = after_det or (
            (t in vocab_words or singular(t) in vocab_words)  # "stack blocks"
            and t not in VERBS
            and t not in BOUNDARY
            and t not in FILLER
            and not verb_here
        )
        if not starts:
            i += 1
            continue
        j = i + 1 if after_det else i
        phrase: list[str] = []
        while j < len(toks) and toks[j] not in BOUNDARY:
            w = toks[j]
            if phrase and w not in vocab_words and _ends_phrase(w, after_det):
                break  # "the drawer open", "the block lying in …", "the block you hold"
            if not phrase and w in CLAUSE | ROTATE | PUSH and w not in vocab_words:
                break  # "a quarter turn", "give it a push", "that is": no object
            if not after_det and w in VERBS and phrase:
                break
            if w not in NP_FILLER:
                phrase.append(singular(w))
            j += 1
        if phrase and set(phrase) <= SIZES:
            phrase = []  # "a little to the right": a measure, not an object
        if len(phrase) > 1 and phrase[-1] in PART_WORDS and phrase[-1] not in vocab_words:
            phrase.pop()  # "the desk surface", "the table top": the desk, the table
        k = i - 1
        while k >= 0 and toks[k] in FILLER:
            k -= 1
        prep = toks[k] if k >= 0 and toks[k] in PREPS else None
        if phrase and set(phrase) <= PART_WORDS - vocab_words and toks[j : j + 1] == ["of"]:
            carried, phrase = prep, []  # "off the top of the stack": off the stack
        if phrase:
            if prep in ("on", "off") and k >= 1 and toks[k - 1] in SWITCH:
                prep = None  # "switch on the lamp": a state, not a place
            if prep == "in" and k >= 1 and toks[k - 1] in PUSH:
                prep = None  # "push in the drawer": a particle of the verb, not a place
            if prep == "of" and k >= 2 and toks[k - 1] == "top" and toks[k - 2] in PREP_ONTO:
                prep = "on"  # "on top of X" puts onto X
            if prep == "of" and carried is not None:
                prep = carried
            carried = None
            if t in OTHER:
                phrase.insert(0, "other")
            if (
                out and prep in ("in", "of") and set(phrase) <= COLOURS and out[-1].end == k
            ):  # "the block in red", "the block of red colour": a colour of the block
                out[-1] = Mention(tuple(phrase) + out[-1].words, out[-1].start, out[-1].prep, j)
            else:
                out.append(Mention(tuple(phrase), i, prep, j))
            ended = j
        i = max(j, i + 1)
    return out


def _ends_phrase(word: str, after_det: bool) -> bool:
    """Whether `word` (not a word of the scene's vocabulary) ends a noun phrase: a verb or an
    adjective of state after the noun ("the drawer open"), a participle or a clause."""
    return (
        word in CLAUSE
        or word in NUMBERS
        or word.isdigit()
        or (after_det and word in VERBS)
        or (word.endswith("s") and (word[:-1] in VERBS or word[:-2] in VERBS))  # "turns on"
        or word in STATES_AFTER_NOUN  # "the led go dark"
        or (len(word) > 5 and word.endswith(("ing", "ly")))  # "lying", "slowly"
        or (len(word) > 4 and word.endswith("ed"))  # "closed", "placed"
    )


# "off the stack", "in your hand", "up in the air", "move your arm to …"
_NOT_OBJECTS = HAND_WORDS | {"stack", "pile", "tower", "air", "arm"}


def phrases(toks: list[str], vocab_words: set[str]) -> tuple[list[Mention], bool]:
    """The mentions, without the words that say an object is held ("the grasped block") and
    without the gripper or a stack as objects ("in your hand", "off the stack") unless the
    scene has such an object; and whether any phrase means the held object."""
    held_ref = bool(set(toks) & HELD_WORDS)
    out = []
    for m in _mentions(toks, vocab_words):
        words = tuple(w for w in m.words if w not in HELD_WORDS or w in vocab_words)
        if words and words[-1] in _NOT_OBJECTS and words[-1] not in vocab_words:
            held_ref = held_ref or words[-1] in HAND_WORDS
            continue
        if words:
            out.append(Mention(words, m.start, m.prep, m.end))
    return out, held_ref


def other_one(mentions: list[Mention]) -> list[Mention]:
    """ "the other one" / "another": the noun of the phrase before ("stack the block on the
    other one" means another block)."""
    out: list[Mention] = []
    for m in mentions:
        if set(m.words) <= OTHER and out:
            m = Mention(("other", out[-1].words[-1]), m.start, m.prep, m.end)
        out.append(m)
    return out


def part_of(word: str, vocab_words: set[str]) -> str:
    """`word` written as one compound of a scene word and a part word ("benchtop": "bench"),
    as that scene word; else `word`."""
    if word in vocab_words:
        return word
    for part in PART_WORDS:
        stem = word.removesuffix(part)
        if stem != word and stem in vocab_words:
            return stem
    return word
