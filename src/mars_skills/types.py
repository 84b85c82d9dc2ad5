"""Small shared type aliases (selectors are Literals, never free strings)."""

from __future__ import annotations

from typing import Literal

VacuumMode = Literal["adhesion", "weld"]
GripperKind = Literal["vacuum", "parallel"]
