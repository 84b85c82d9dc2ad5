"""Exact-input memos: values of pure functions, reused only for the very same inputs.

Perception refits each object every update, though between two frames of a still scene
(a noise-free camera, the arm working elsewhere) an object's points are often the very same
numbers, and a fixture posed by the map has the same box every update. `LastValues`: per slot
(an object's name or track id) the last inputs byte for byte — with their shapes and dtypes —
and the value computed from them; the same inputs give that value back, any other input
computes afresh and replaces it. `RecentValues`: many small items (silhouettes, pairs of
nodes) by the exact key of their inputs, kept over two updates. There is no tolerance, so a
remembered value is exactly what the function returns: no memo can be stale, only missed
(under depth noise a fitted object's always is, at the cost of copying its inputs once).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Generic, TypeVar

import numpy as np

T = TypeVar("T")

_LAYOUTS: dict[tuple[np.dtype, tuple[int, ...]], str] = {}  # (dtype, shape) -> its key text


def input_key(inputs: Sequence[np.ndarray | float | bool | str | None]) -> bytes:
    """The exact identity of some inputs: each array's dtype, shape and bytes (C order),
    each scalar's repr (floats by their exact value). The dtypes, shapes and reprs lead, so
    they fix where each array's bytes start and end."""
    meta: list[str] = []
    data: list[bytes] = []
    for x in inputs:
        if isinstance(x, np.ndarray):
            layout = (x.dtype, x.shape)
            text = _LAYOUTS.get(layout)
            if text is None:  # formatting is most of a small array's cost: remember it
                text = _LAYOUTS[layout] = f"{x.dtype.str}{x.shape}"
                if len(_LAYOUTS) > 4096:
                    _LAYOUTS.clear()
            meta.append(text)
            data.append(x.tobytes())
        else:
            meta.append(repr(x))
    return "\x00".join(meta).encode() + b"\x00" + b"".join(data)


class LastValues(Generic[T]):
    """`memo.get(slot, inputs, fn, *args)`: `fn(*args)` unless `slot` last saw exactly
    `inputs` (everything `fn`'s result depends on; see the module docstring); `clear()`
    forgets every slot (a new episode)."""

    def __init__(self) -> None:
        self._last: dict[str, tuple[bytes, T]] = {}
        self.hits = 0
        self.misses = 0

    def get(
        self,
        slot: str,
        inputs: Sequence[np.ndarray | float | bool | str | None],
        fn: Callable[..., T],
        *args: object,
    ) -> T:
        key = input_key(inputs)
        last = self._last.get(slot)
        if last is not None and last[0] == key:
            self.hits += 1
            return last[1]
        self.misses += 1
        value = fn(*args)
        self._last[slot] = (key, value)
        return value

    def keep(self, slots: set[str]) -> None:
        """Forget the slots not in `slots` (objects gone from the scene)."""
        for slot in [s for s in self._last if s not in slots]:
            del self._last[slot]

    def clear(self) -> None:
        self._last.clear()


class RecentValues(Generic[T]):
    """Values by the exact key of their inputs (`input_key`), for many small items at once:
    `get_many(keys, compute)` computes only the keys seen neither in this update nor in the
    last one, in one batched call; `advance()` starts the next update (anything unused in
    the last two is forgotten)."""

    def __init__(self) -> None:
        self._now: dict[bytes, T] = {}
        self._last: dict[bytes, T] = {}

    def get_many(
        self, keys: Sequence[bytes], compute: Callable[[list[int]], Sequence[T]]
    ) -> list[T]:
        """The value of each key; `compute(indices)` gives those of the keys at `indices`
        that are not remembered (in that order)."""
        missing: list[int] = []
        wanted: set[bytes] = set()
        for i, k in enumerate(keys):
            if k in self._now or k in wanted:
                continue
            if k in self._last:
                self._now[k] = self._last[k]
            else:
                missing.append(i)
                wanted.add(k)
        if missing:
            for i, v in zip(missing, compute(missing), strict=True):
                self._now[keys[i]] = v
        return [self._now[k] for k in keys]

    def advance(self) -> None:
        self._last, self._now = self._now, {}

    def clear(self) -> None:
        self._now.clear()
        self._last.clear()
