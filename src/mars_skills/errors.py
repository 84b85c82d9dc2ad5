"""The project's exceptions: one root, a few specific kinds.

User mistakes (a bad name, a malformed file) raise a subclass of `MarsError` whose message is one
line naming what is wrong, where, and the valid options. The CLI prints that line and exits 2;
it never shows a traceback for them.
"""

from __future__ import annotations

from collections.abc import Iterable


class MarsError(Exception):
    """Root of every error this package raises on purpose."""


class UnknownNameError(MarsError, KeyError):
    """A scene, robot, task, camera or object name that does not exist."""

    def __init__(self, kind: str, name: str, valid: Iterable[str], hint: str = "") -> None:
        self.kind, self.name, self.valid = kind, name, sorted(valid)
        extra = f" ({hint})" if hint else ""
        super().__init__(
            f"unknown {kind} {name!r}; valid: {', '.join(self.valid) or '(none)'}{extra}"
        )

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class SceneFileError(MarsError):
    """A scene file that cannot be read or does not match the scene format."""

    def __init__(self, path: str, field: str, problem: str) -> None:
        self.path, self.field, self.problem = path, field, problem
        where = f"{path}: {field}" if field else path
        super().__init__(f"{where}: {problem}")


class FieldProblem(ValueError):
    """Raised inside a file model's validator to name the field at fault (e.g.
    `tasks[close_drawer].start.drawer`); the loader turns it into a SceneFileError for it."""

    def __init__(self, field: str, problem: str) -> None:
        self.field, self.problem = field, problem
        super().__init__(f"{field}: {problem}")


class LinkLost(MarsError, ConnectionError):
    """The link to a robot or a camera went down (a lab backend: a socket closed, the
    controller fell silent or dropped active control). The executor ends the skill with status
    `link_lost`; the loop ends the trial without a verdict and reconnects at the next reset."""
