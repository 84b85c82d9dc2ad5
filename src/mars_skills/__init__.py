"""MARS: Model-based Acquisition and Retrieval of Skills."""

import os as _os
import sys as _sys

# Headless rendering: on Linux MuJoCo must pick EGL before it is first imported (software Mesa
# where there is no GPU). A user's own MUJOCO_GL (osmesa, glfw) wins.
if _sys.platform.startswith("linux"):
    _os.environ.setdefault("MUJOCO_GL", "egl")

from mars_skills.errors import MarsError, SceneFileError, UnknownNameError

__version__ = "0.1.0"
__all__ = ["MarsError", "SceneFileError", "UnknownNameError", "__version__"]
