"""Headless OpenGL backend selection for MuJoCo: EGL, else OSMesa, chosen before mujoco is imported.

MuJoCo reads ``MUJOCO_GL`` once, at import, so the choice must be made first; a cheap ctypes
probe tells whether a backend's libraries initialise. ``LP_NUM_THREADS=0`` makes Mesa's
llvmpipe rasterise in the calling thread, the fastest setting for small frames.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

# Debian packages that provide each backend's libraries (for the error message).
PACKAGES = {"egl": "libegl1 libegl-mesa0 libgl1-mesa-dri", "osmesa": "libosmesa6"}

_EGL_PLATFORM_DEVICE_EXT = 0x313F
_OSMESA_RGBA = 0x1908


class RenderBackendError(RuntimeError):
    """No headless OpenGL backend works: says which were tried, why each failed, and what to install."""


@dataclass(frozen=True)
class BackendChoice:
    """The backend in effect (``None`` if none works), the failure of each one tried, and whether
    mujoco was imported before the choice could be made."""

    backend: str | None
    failures: tuple[tuple[str, str], ...]
    too_late: bool = False


def _probe_egl() -> None:
    """Initialise an EGL device display the way MuJoCo's EGL backend does (raises OSError if impossible)."""
    lib = ctypes.CDLL("libEGL.so.1")
    lib.eglGetProcAddress.restype = ctypes.c_void_p
    lib.eglGetProcAddress.argtypes = [ctypes.c_char_p]
    lib.eglInitialize.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    lib.eglTerminate.argtypes = [ctypes.c_void_p]

    def ext(name: bytes, proto: Any) -> Callable[..., Any]:
        address = lib.eglGetProcAddress(name)
        if not address:
            raise OSError(f"libEGL lacks {name.decode()} (no EGL device platform)")
        return proto(address)

    query_devices = ext(
        b"eglQueryDevicesEXT",
        ctypes.CFUNCTYPE(ctypes.c_uint, ctypes.c_int, ctypes.POINTER(ctypes.c_void_p), ctypes.POINTER(ctypes.c_int)),
    )
    platform_display = ext(
        b"eglGetPlatformDisplayEXT", ctypes.CFUNCTYPE(ctypes.c_void_p, ctypes.c_uint, ctypes.c_void_p, ctypes.c_void_p)
    )
    devices, count = (ctypes.c_void_p * 16)(), ctypes.c_int(0)
    if not query_devices(16, devices, ctypes.byref(count)) or count.value == 0:
        raise OSError("EGL found no device (is a Mesa or vendor EGL driver installed?)")
    for device in devices[: count.value]:
        display = platform_display(_EGL_PLATFORM_DEVICE_EXT, device, None)
        if display and lib.eglInitialize(display, None, None):
            lib.eglTerminate(display)
            return
    raise OSError(f"none of the {count.value} EGL device(s) could be initialised")


def _probe_osmesa() -> None:
    """Create and drop an OSMesa context (raises OSError if impossible)."""
    name = ctypes.util.find_library("OSMesa") or "libOSMesa.so.8"
    lib = ctypes.CDLL(name)
    lib.OSMesaCreateContextExt.restype = ctypes.c_void_p
    lib.OSMesaCreateContextExt.argtypes = [ctypes.c_uint, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_void_p]
    lib.OSMesaDestroyContext.argtypes = [ctypes.c_void_p]
    context = lib.OSMesaCreateContextExt(_OSMESA_RGBA, 24, 8, 0, None)
    if not context:
        raise OSError("OSMesaCreateContextExt returned NULL")
    lib.OSMesaDestroyContext(context)


PROBES: dict[str, Callable[[], None]] = {"egl": _probe_egl, "osmesa": _probe_osmesa}
_choice: BackendChoice | None = None
_context_ok = False


def select_backend() -> BackendChoice:
    """Set ``MUJOCO_GL`` to the first working backend (the user's own choice if set); idempotent, never raises."""
    global _choice
    if _choice is not None:
        return _choice
    os.environ.setdefault("LP_NUM_THREADS", "0")
    requested = os.environ.get("MUJOCO_GL", "").strip().lower()
    too_late = "mujoco" in sys.modules  # it has already read MUJOCO_GL
    if too_late or (requested and requested not in PROBES):
        _choice = BackendChoice(requested or "glfw", (), too_late)
        return _choice
    failures = []
    for backend in [requested] if requested else list(PROBES):
        try:
            PROBES[backend]()
        except OSError as err:
            failures.append((backend, str(err)))
            continue
        os.environ["MUJOCO_GL"] = backend
        _choice = BackendChoice(backend, tuple(failures))
        return _choice
    _choice = BackendChoice(None, tuple(failures))
    return _choice


def backend_error(choice: BackendChoice, cause: BaseException | None = None) -> RenderBackendError:
    """The error to raise when rendering cannot start: backends tried, their errors, packages to install."""
    lines = ["cannot create an offscreen OpenGL context for MuJoCo rendering."]
    for backend, why in choice.failures:
        lines.append(f"  tried MUJOCO_GL={backend}: {why} (Debian packages: {PACKAGES[backend]})")
    if choice.backend is not None:
        lines.append(f"  MUJOCO_GL={choice.backend} is in effect but creating a context failed: {cause!r}")
    if choice.too_late:
        lines.append(
            "  mujoco was imported before pytest_wmrobust.envs, so no backend could be chosen:"
            " set MUJOCO_GL=egl (or osmesa) before importing mujoco"
        )
    lines.append(f"Install EGL ({PACKAGES['egl']}) or OSMesa ({PACKAGES['osmesa']}), or set MUJOCO_GL.")
    return RenderBackendError("\n".join(lines))


def ensure_gl_context() -> None:
    """Create (and drop) one tiny MuJoCo GL context, once per process; RenderBackendError if impossible."""
    global _context_ok
    if _context_ok:
        return
    choice = select_backend()
    if choice.backend is None:
        raise backend_error(choice)
    import mujoco

    try:
        context = mujoco.GLContext(1, 1)
        context.make_current()
        # Some backends (GLFW without a display) only warn; making an MjrContext is the real test.
        mujoco.MjrContext(mujoco.MjModel.from_xml_string("<mujoco/>"), 0).free()
        context.free()
    except Exception as err:  # the backends raise ImportError, RuntimeError, GLError or mujoco.FatalError
        raise backend_error(choice, err) from err
    _context_ok = True
