"""Errors of the lab server (`mars lab serve`)."""

from __future__ import annotations

from mars_skills.errors import MarsError


class LabError(MarsError):
    """The lab cannot start or was misconfigured (a port in use, a bad fault spec)."""
