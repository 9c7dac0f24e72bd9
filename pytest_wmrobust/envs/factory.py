"""``make(name)``: the environments by name."""

from __future__ import annotations

from .cube import CubeEnv
from .gl_backend import ensure_gl_context
from .manip_env import ManipEnv
from .render_settings import FAST, RenderSettings
from .scene_drawer import SceneDrawerEnv

ENVS: dict[str, type[ManipEnv]] = {SceneDrawerEnv.name: SceneDrawerEnv, CubeEnv.name: CubeEnv}
ENV_NAMES = tuple(ENVS)  # ``registry.ENVS``, which option parsing reads without importing mujoco (checked in tests)


def make(name: str, render_settings: RenderSettings = FAST, seed: int = 0) -> ManipEnv:
    """Build an env (``"scene-drawer"`` or ``"cube"``) reset to the seeded episode ``seed``.

    ``render_settings`` other than ``FAST`` are for ``--wm-render ogbench`` (upstream models trained on
    OGBench's default renders), benchmarks and checks: every condition of a run sees frames rendered the same way.
    """
    if name not in ENVS:
        raise ValueError(f"unknown env {name!r}; allowed: {', '.join(ENV_NAMES)}")
    ensure_gl_context()
    return ENVS[name](render_settings, seed)
