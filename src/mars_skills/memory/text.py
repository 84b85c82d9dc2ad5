"""Text similarity without a model download: words, light stemming, synonyms and BM25.

`terms("Put the mugs into the bin")` → `["place", "cup", "in", "basket"]`: lowercase words,
a few stop words dropped, synonyms mapped to one word of their group (`SYNONYMS`), then a
suffix-stripping stemmer light enough to keep object names readable ("drawers" → "drawer",
"placed"/"placing"/"place" → "plac"). `BM25` ranks documents for a query (Robertson's Okapi
BM25, k1 = 1.2, b = 0.75) with one sparse matrix product, and says which terms contributed.

`TextScorer` is the plug-in point for other text models: an embedding backend (an optional
extra, not implemented here) is a factory `(documents) -> TextScorer` whose `scores` returns
cosine similarities mapped to [0, 1], passed to `retrieval.search(text_model=...)`.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from collections.abc import Sequence
from typing import Protocol

import numpy as np
from scipy import sparse

_STOP = """a an the to of and or it its this that these those with for by at as is are be been
then please robot you me my your so which while now first again just also there here can could
would should will must do does"""
STOP_WORDS = frozenset(_STOP.split())

# Each group: the word every member maps to, then its members. Domain words of tabletop and
# CALVIN manipulation; a word belongs to one group only.
_GROUPS: dict[str, tuple[str, ...]] = {
    "place": ("put", "set", "drop", "deposit", "lay", "stow", "position", "store", "insert"),
    "pick": ("grab", "grasp", "take", "lift", "raise", "fetch", "get", "grip", "seize", "hold"),
    "press": ("hit", "tap", "depress", "click", "punch", "activate"),
    "close": ("shut",),
    "move": ("carry", "transport", "bring", "shift", "relocate"),
    "rotate": ("twist", "spin"),
    "push": ("shove", "nudge"),
    "cup": ("mug", "beaker", "tumbler", "glass", "teacup"),
    "basket": ("bin", "crate", "hamper", "tub", "bucket"),
    "block": ("cube", "brick", "blocks", "cubes", "bricks"),
    "slider": ("door", "sliding"),
    "switch": ("lever", "toggle"),
    "light": ("lamp", "bulb", "lightbulb"),
    "pad": ("mat", "marker"),
    "stack": ("pile", "heap"),
    "concave": ("hollow", "concaved", "opentop"),
    "large": ("big", "huge"),
    "small": ("tiny", "little"),
    "in": ("into", "inside", "within"),
    "on": ("onto", "atop"),
    "side": ("sideways", "lateral", "wall"),
}
SYNONYMS: dict[str, str] = {w: head for head, words in _GROUPS.items() for w in words}
_WORD = re.compile(r"[a-z0-9]+")


def stem(word: str) -> str:
    """A light suffix stripper: plural -s/-es/-ies, -ed, -ing, -ly, -ward(s), a final -e,
    doubled final consonants ("dropped" → "drop"); words of three letters or fewer stay."""
    w = word
    if len(w) <= 3:
        return w
    if w.endswith("ies") and len(w) > 4:
        w = w[:-3] + "y"
    elif w.endswith(("sses", "xes", "ches", "shes", "zes")):
        w = w[:-2]
    elif w.endswith("s") and not w.endswith(("ss", "us", "is")):
        w = w[:-1]
    for suffix in ("wards", "ward", "ing", "ed", "ly"):
        if w.endswith(suffix) and len(w) - len(suffix) >= 3:
            w = w[: -len(suffix)]
            if len(w) > 3 and w[-1] == w[-2] and w[-1] not in "lsz":
                w = w[:-1]
            break
    if len(w) > 4 and w.endswith("e"):
        w = w[:-1]
    return w


_STEMMED_SYNONYMS = {
    **{stem(w): stem(head) for w, head in SYNONYMS.items()},
    **{w: stem(head) for w, head in SYNONYMS.items()},
}


# Phrasal verbs: the particle adds nothing ("pick up" = "pick", "put down" = "put").
_PARTICLES = frozenset({("pick", "up"), ("plac", "down"), ("move", "over")})


def terms(text: str) -> list[str]:
    """The index terms of `text` (see the module docstring); snake_case names split;
    the particle of a phrasal verb dropped."""
    out: list[str] = []
    for w in _WORD.findall(text.lower().replace("_", " ")):
        if w in STOP_WORDS:
            continue
        s = _STEMMED_SYNONYMS.get(w) or stem(w)
        t = _STEMMED_SYNONYMS.get(s, s)
        if out and (out[-1], t) in _PARTICLES:
            continue
        out.append(t)
    return out


class TextScorer(Protocol):
    """Relevance of every indexed document to a query."""

    def scores(self, query: str) -> np.ndarray:
        """(n_documents,) relevance in [0, 1]; the best document 1 unless none matches."""
        ...

    def explain(self, query: str, document: int, top: int = 3) -> list[str]:
        """The query terms that contributed most to `document`'s score, best first."""
        ...


class BM25:
    """Okapi BM25 over documents given as texts (see `terms`), scores min-max normalised
    to [0, 1] per query (0 everywhere when no document shares a term with the query)."""

    def __init__(self, documents: Sequence[str], k1: float = 1.2, b: float = 0.75) -> None:
        counts = [Counter(terms(d)) for d in documents]
        vocab: dict[str, int] = {}
        rows, cols, tfs = [], [], []
        for i, c in enumerate(counts):
            for t, n in c.items():
                rows.append(i)
                cols.append(vocab.setdefault(t, len(vocab)))
                tfs.append(n)
        n_docs = len(documents)
        tf = np.asarray(tfs, dtype=float)
        length = np.array([sum(c.values()) for c in counts], dtype=float)
        avg = float(length.mean()) if n_docs and length.mean() > 0 else 1.0
        df = np.bincount(np.asarray(cols, dtype=int), minlength=len(vocab)).astype(float)
        idf = np.log1p((n_docs - df + 0.5) / (df + 0.5))
        r = np.asarray(rows, dtype=int)
        c_ = np.asarray(cols, dtype=int)
        weight = idf[c_] * tf * (k1 + 1.0) / (tf + k1 * (1.0 - b + b * length[r] / avg))
        self.vocab = vocab
        self._term_of = list(vocab)  # column -> term (dicts keep insertion order)
        self.n_documents = n_docs
        self._w = sparse.csc_matrix((weight, (r, c_)), shape=(n_docs, len(vocab)))

    @classmethod
    def fit(cls, documents: Sequence[str]) -> BM25:
        return cls(documents)

    def _columns(self, query: str) -> list[int]:
        return sorted({self.vocab[t] for t in terms(query) if t in self.vocab})

    def scores(self, query: str) -> np.ndarray:
        cols = self._columns(query)
        if not cols or self.n_documents == 0:
            return np.zeros(self.n_documents)
        raw = np.asarray(self._w[:, cols].sum(axis=1)).ravel()
        top = float(raw.max())
        return raw / top if top > 0 else raw

    def explain(self, query: str, document: int, top: int = 3) -> list[str]:
        cols = self._columns(query)
        if not cols:
            return []
        row = self._w[document, cols].toarray().ravel()
        ranked = sorted(zip(row, cols, strict=True), key=lambda x: -x[0])
        return [self._term_of[c] for w, c in ranked[:top] if w > 0 and not math.isnan(w)]
