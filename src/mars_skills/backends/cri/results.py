"""What the CRI client reports: link state, STATUS samples, command and motion results.

Small frozen values; the client never raises for what the controller answers (robots.md §4.7
lists the cases: CMDERROR, no answer in time, EXECERROR, a dropped connection).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Literal

from mars_skills.backends.cri.messages import ControllerMessage, Status

LinkStateName = Literal["disconnected", "connected", "lost", "closed"]
CommandStatus = Literal["ok", "error", "timeout", "link_lost", "busy"]
ExecStatus = Literal["done", "exec_error", "stopped", "timeout", "link_lost", "no_motion"]


@dataclass(frozen=True)
class LinkState:
    """The connection: `state`, why it got there, and when (`time.monotonic()` seconds)."""

    state: LinkStateName
    reason: str
    since_s: float


@dataclass(frozen=True)
class StatusSample:
    """The latest STATUS and when it arrived (`time.monotonic()` seconds)."""

    status: Status
    received_s: float

    def age_s(self) -> float:
        """Seconds since this STATUS arrived."""
        return time.monotonic() - self.received_s


@dataclass(frozen=True)
class CommandResult:
    """What became of one command: `ok` (CMDACK or the expected reply), `error` (CMDERROR, with
    its text in `reason`), `timeout`, `link_lost`, or `busy` (a move while another runs)."""

    status: CommandStatus
    command: str
    counter: int | None = None
    reason: str = ""
    reply: ControllerMessage | None = None

    @property
    def ok(self) -> bool:
        """The controller accepted the command."""
        return self.status == "ok"


@dataclass(frozen=True)
class ExecResult:
    """How the awaited motion ended: `done` (EXECEND), `exec_error` (EXECERROR; text in
    `reason`), `stopped` (by `stop()`), `timeout`, `link_lost`, or `no_motion` (none pending)."""

    status: ExecStatus
    reason: str = ""

    @property
    def ok(self) -> bool:
        """The motion reached its target."""
        return self.status == "done"


@dataclass(frozen=True)
class ClientStats:
    """Counts for diagnostics: messages in, malformed ones, bytes skipped, replies nobody awaited,
    EXECEND/EXECERROR without a pending motion, ALIVEJOG messages sent."""

    messages: int
    malformed: int
    skipped_bytes: int
    unmatched_replies: int
    stray_exec_ends: int
    alive_sent: int
