"""The OpenGL backend of offscreen rendering: chosen before MuJoCo is imported, or what to install.

MuJoCo picks its GL backend from ``MUJOCO_GL`` when it is imported (``glfw``, which needs a
display, when unset). A headless Linux process that sets none gets ``egl`` where ``libEGL`` is
found, else ``osmesa`` where ``libOSMesa`` is (:func:`choose_backend`, called by the command line
before anything imports MuJoCo); a library user sets ``MUJOCO_GL`` themselves.
"""

from __future__ import annotations

import ctypes.util
import os
import sys

#: What to install where no backend can be had: the end of every message saying so.
INSTALL_HINT = (
    "headless rendering needs an OpenGL library: Debian/Ubuntu `apt-get install libegl1` (MUJOCO_GL=egl) "
    "or `apt-get install libosmesa6` (MUJOCO_GL=osmesa); on a desktop, a display"
)


def has_display() -> bool:
    """Whether a window can be opened: always on macOS and Windows, on Linux with ``DISPLAY`` or ``WAYLAND_DISPLAY``."""
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def choose_backend() -> str | None:
    """Set ``MUJOCO_GL`` for a headless Linux process without one; return it (``None``: MuJoCo's default)."""
    if "MUJOCO_GL" not in os.environ and not has_display():
        for backend, library in (("egl", "EGL"), ("osmesa", "OSMesa")):
            if ctypes.util.find_library(library):
                os.environ["MUJOCO_GL"] = backend
                break
    return os.environ.get("MUJOCO_GL")


__all__ = ["INSTALL_HINT", "choose_backend", "has_display"]
