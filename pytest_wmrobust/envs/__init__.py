"""OGBench manipulation envs with a 224x224 camera, exact state restore and fast, fixed rendering.

Importing this package chooses the GL backend (``gl_backend``, no mujoco import); the env
classes, which import mujoco and ogbench, load on first attribute access.
"""

from importlib import import_module
from typing import Any

from .gl_backend import RenderBackendError, select_backend

select_backend()

_LAZY = {
    "ENV_NAMES": "factory",
    "make": "factory",
    "ManipEnv": "manip_env",
    "OracleDriver": "oracle",
    "FAST": "render_settings",
    "OGBENCH_DEFAULT": "render_settings",
    "RENDERS": "render_settings",
    "RenderSettings": "render_settings",
    "EnvState": "state",
}
__all__ = ["RenderBackendError", "select_backend", *_LAZY]


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(import_module(f".{_LAZY[name]}", __name__), name)
