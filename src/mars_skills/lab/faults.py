"""Fault injection for the lab's CRI controller: what goes wrong, and when.

Times are seconds since the server started (its clock follows the wall clock). A `link_loss`
closes every client connection (the server keeps listening); an `exec_error` aborts the first
motion running at or after its time with EXECERROR; an `estop` stops the arm, sets the e-stop
state and refuses motion until `CMD Reset` (then `CMD Enable`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Literal, cast, get_args

from mars_skills.lab.errors import LabError

FaultKind = Literal["link_loss", "exec_error", "estop"]
FAULT_KINDS: tuple[str, ...] = get_args(FaultKind)


@dataclass(frozen=True)
class Fault:
    """One injected fault: `kind` at `at_s` seconds after the server starts."""

    kind: FaultKind
    at_s: float

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise LabError(f"unknown fault {self.kind!r}; valid: {', '.join(FAULT_KINDS)}")
        if not (math.isfinite(self.at_s) and self.at_s >= 0):
            raise LabError(f"fault {self.kind} at {self.at_s!r} s: the time must be ≥ 0 seconds")


def parse_fault(text: str) -> Fault:
    """`KIND@SECONDS` (e.g. `estop@12.5`) as a `Fault`; LabError naming the valid kinds."""
    kind, sep, at = text.partition("@")
    try:
        at_s = float(at)
    except ValueError:
        at_s = math.nan
    if not sep or math.isnan(at_s):
        raise LabError(
            f"--fault {text!r}: write KIND@SECONDS, e.g. estop@12.5 (kinds: "
            f"{', '.join(FAULT_KINDS)})"
        )
    return Fault(cast(FaultKind, kind.strip()), at_s)


FaultLike = Fault | tuple[str, float]
"""A `Fault`, or a `(kind, at_s)` pair such as `("estop", 2.0)`."""


def as_faults(faults: Iterable[FaultLike]) -> tuple[Fault, ...]:
    """The faults as `Fault`s in time order; LabError for an unknown kind or a bad time."""
    out = [f if isinstance(f, Fault) else Fault(cast(FaultKind, f[0]), float(f[1])) for f in faults]
    return tuple(sorted(out, key=lambda f: f.at_s))
