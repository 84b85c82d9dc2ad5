"""English words the offline grounding reads (`agents/intent.py`): variants folded to one
spelling, determiners, fillers, prepositions, directions, state words and verbs by family;
and the word-level readers: `tokens`, `singular`, `fold`, `direction_said`.
General English only: no word here names a scene's object or maps one object class onto
another ("cupboard" and "cabinet" are one piece of furniture; a mug is not a cup)."""

from __future__ import annotations

import re

# English, not scene knowledge: spelling variants and words with the same meaning
VARIANTS = {
    "leftwards": "left",
    "leftward": "left",
    "rightwards": "right",
    "rightward": "right",
    "left-hand": "left",
    "right-hand": "right",
    "lefthand": "left",
    "righthand": "right",
    "upwards": "up",
    "upward": "up",
    "downwards": "down",
    "downward": "down",
    "anticlockwise": "left",
    "counterclockwise": "left",
    "counter-clockwise": "left",
    "anti-clockwise": "left",
    "clockwise": "right",
    "grey": "gray",
    "crimson": "red",
    "scarlet": "red",
    "navy": "blue",
    "azure": "blue",
    "magenta": "pink",
    "violet": "purple",
    "big": "large",
    "huge": "large",
    "little": "small",
    "tiny": "small",
    "switched": "switch",
    "turned": "turn",
    "cupboard": "cabinet",  # the same piece of furniture
    "opened": "open",
    "closed": "close",
    "upper": "top",
    "uppermost": "top",
    "topmost": "top",
    "coloured": "colored",  # British spelling; "the red coloured block" is the red block
    "colour": "color",
    "different": "other",  # "on a different block"
}
# head nouns that name any movable object ("the grasped object", "place the item in …")
GENERIC_NOUNS = {"object", "item", "thing", "piece", "part"}
# shape nouns: a box-like movable object, best one whose sides are nearly equal
SHAPE_NOUNS = {"cube"}
COLOURS = {
    "red",
    "green",
    "blue",
    "yellow",
    "orange",
    "purple",
    "pink",
    "brown",
    "black",
    "white",
    "gray",
    "cyan",
    "silver",
    "gold",
    "beige",
}
SIZES = {"small", "large"}
DETERMINERS = {
    "the",
    "a",
    "an",
    "this",
    "that",
    "these",
    "those",
    "my",
    "your",
    "its",
    "their",
    "another",
}
# "on another block", "off the bottom one": not the one already named or held
OTHER = {"another", "other", "bottom"}
FILLER = {
    "please",
    "could",
    "would",
    "will",
    "you",
    "can",
    "kindly",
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
    "them",
    "i",
    "want",
    "need",
    "like",
    "let's",
    "lets",
    "us",
    "try",
    "just",
    "gently",
    "carefully",
    "slowly",
    "quickly",
    "so",
    "way",
    "all",
    "one",
    "side",
    "are",
    "is",
    "am",
    "currently",
    "still",
    "being",
    "colored",
    "color",  # "the block of red colour"
}
NP_FILLER = FILLER - {"can"}  # after "the", "can" is a can
PREP_INTO = {"in", "into", "inside", "within"}
PREP_ONTO = {"on", "onto", "atop", "upon", "over"}
PREPS = (
    PREP_INTO
    | PREP_ONTO
    | {
        "to",
        "from",
        "off",
        "with",
        "at",
        "by",
        "of",
        "toward",
        "towards",
        "out",
        "up",
        "down",
        "away",
        "back",
        "under",
        "below",
        "beside",
        "next",
        "near",
        "behind",
        "until",
        "using",
        "along",
        "across",
        "through",
        "around",
        "against",
        "between",
        "above",
        "beneath",
        "underneath",
        "outside",
    }
)
DIRECTIONS = {"left", "right"}
DOWN = {"down", "lower"}  # a lever pushed down or lowered: off
STATES_ON = {"on", "activate", "enable", "light", "illuminate", "shine", "glow"}
STATES_OFF = {"off", "deactivate", "disable", "dark", "extinguish"}
# state words that end a noun phrase after its noun ("make the led go dark"); "light" is
# also a noun ("the green light"), "on"/"off" are prepositions already
STATES_AFTER_NOUN = (STATES_ON | STATES_OFF) - {"on", "off", "light"}
OPEN = {"open", "pull", "extend"}
CLOSE = {"close", "shut"}
LIFT = {
    "lift",
    "raise",
    "pick",
    "grab",
    "grasp",
    "take",
    "hold",
    "elevate",
    "get",
    "remove",
    "retrieve",
    "fetch",
    "collect",
}
PLACE = {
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
    "stow",
    "carry",
    "leave",
    "release",
    "lay",
    "position",
    "return",
}
PUSH = {"push", "shove", "nudge", "slide", "sweep", "shift", "move", "drag"}
ROTATE = {"rotate", "turn", "twist", "spin"}
PRESS = {"press", "hit", "tap", "click", "depress", "push"}
SWITCH = {"switch", "flip", "toggle", "turn", "activate", "deactivate", "enable", "disable"}
VERBS = (
    OPEN
    | CLOSE
    | LIFT
    | PLACE
    | PUSH
    | ROTATE
    | PRESS
    | SWITCH
    | {
        "stack",
        "unstack",
        "separate",
        "split",
        "make",
        "get",
        "let",
    }
)
BOUNDARY = PREPS | DIRECTIONS | DETERMINERS | {",", ".", ";", "!", "?", "and", "then"}

CLAUSE = {
    "that",
    "which",
    "who",
    "where",
    "hold",
    "lying",
    "should",
    "must",
    "be",
    "again",
    "completely",
    "fully",
    "entirely",
    "halfway",
    "degree",
    "half",
    "quarter",
    "once",
    "twice",
    "more",
    "bit",  # "a bit to the right"
    "tad",
    "slightly",
    "have",  # "the block you have (got)"
    "has",
    "got",
    # verbs of a clause after the noun ("so that the led goes off")
    "goes",
    "comes",
    "becomes",
    "stays",
    "falls",
    "lands",
    "needs",
}
NUMBERS = {
    "one",
    "two",
    "three",
    "four",
    "five",
    "ten",
    "twenty",
    "thirty",
    "forty",
    "forty-five",
    "fifty",
    "sixty",
    "ninety",
    "hundred",
}


# a part of an object's extent, not an object: "the top of the stack", "the desk surface"
PART_WORDS = {"top", "surface", "bottom", "middle", "center", "centre", "edge", "front", "rear"}
RELATIVE = {"that", "which", "who"}  # after a noun phrase: a clause about it follows
CLAUSE_START = {",", ";", "and", "then", "to", "please"}
PRONOUNS = {"it", "this", "that"}  # with nothing else named to move: the held object


def singular(word: str) -> str:
    """English plural to singular for the nouns a scene uses ("boxes" → "box")."""
    if len(word) > 4 and word.endswith("ies"):
        return word[:-3] + "y"
    if len(word) > 4 and word.endswith(("ches", "shes", "xes", "sses")):
        return word[:-2]
    if len(word) > 3 and word.endswith("s") and not word.endswith(("ss", "us", "is")):
        return word[:-1]
    return word


def fold(word: str) -> str:
    """One spelling for an English variant ("leftwards" → "left", "grey" → "gray")."""
    return VARIANTS.get(word, word)


def tokens(text: str) -> list[str]:
    """Lower-case words and the punctuation that ends a phrase, English variants folded
    ("pink-coloured" is "pink")."""
    text = re.sub(r"\b([a-z]+)-colou?red\b", r"\1", text.lower().replace("\u2019", "'"))
    text = re.sub(r"\blet go( of)?\b", "release", text)
    text = re.sub(r"\b(counter|anti)[\s-]+clockwise\b", "counterclockwise", text)
    text = re.sub(r"'re\b", " are", re.sub(r"'m\b", " am", re.sub(r"'ve\b", " have", text)))
    text = re.sub(r"\b(it|that|what|which)'s\b", r"\1 is", text)
    return [fold(t) for t in re.findall(r"[a-z0-9][a-z0-9'\-]*|[,.;!?]", text)]


def direction_said(text: str) -> str:
    """The way `text` says to move or set something: "left"/"right" when it names one side
    only, else "off"/"on" by its state words, else "" (a remembered skill's instruction,
    compared with a new intent's direction before the skill is reused)."""
    has = set(tokens(text))
    if ("left" in has) != ("right" in has):
        return "left" if "left" in has else "right"
    if has & STATES_OFF:
        return "off"
    return "on" if has & STATES_ON else ""
