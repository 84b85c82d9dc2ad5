"""The gripper policy: a binary controller, always open/closed or triggered by TCP distance."""

from __future__ import annotations

from dataclasses import dataclass

from mars_skills.skill import GripperPolicy


@dataclass
class GripperLatch:
    """Runs one `GripperPolicy` over a skill's execution.

    `closed(d_m)` takes the distance d_t (m) from the TCP to the policy's reference at this tick
    and returns whether the gripper should be closed (vacuum on). Triggered modes switch once and
    stay switched: `close_when_near` starts open and closes the first time d_t < τ;
    `open_when_near` starts closed and opens at d_t < τ; the `_far` modes use d_t > τ.
    """

    policy: GripperPolicy
    triggered: bool = False

    def initial_closed(self) -> bool:
        return self.policy.mode in ("always_closed", "open_when_near", "open_when_far")

    def closed(self, d_m: float) -> bool:
        mode, tau = self.policy.mode, self.policy.tau_m
        if mode == "always_open":
            return False
        if mode == "always_closed":
            return True
        if not self.triggered:
            near = d_m < tau
            self.triggered = near if mode.endswith("_near") else d_m > tau
        start_closed = self.initial_closed()
        return (not start_closed) if self.triggered else start_closed
