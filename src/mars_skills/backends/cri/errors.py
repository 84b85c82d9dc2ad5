"""CRI errors: raised only for misuse (bad arguments) and for a controller that cannot be reached.

Everything the controller answers (a rejected command, a failed motion, a lost link) is a typed
result instead; see `client.CommandResult` and `client.ExecResult`.
"""

from __future__ import annotations

from mars_skills.errors import MarsError


class CRIError(MarsError):
    """Root of the CRI backend's errors."""


class CRIArgumentError(CRIError, ValueError):
    """A command argument outside what the protocol allows; the message names the valid range."""


class CRIConnectionError(CRIError, ConnectionError):
    """The controller could not be reached (connect refused, timed out, unknown host)."""
