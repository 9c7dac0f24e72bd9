"""``scene-drawer``: OGBench's visual scene env with drawer-only tasks (open or close the drawer)."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from ogbench.manipspace.envs.scene_env import SceneEnv
from ogbench.manipspace.oracles.markov.drawer_markov import DrawerMarkovOracle
from ogbench.manipspace.oracles.plan.drawer_plan import DrawerPlanOracle

from .manip_env import ManipEnv
from .render_settings import RenderSettings, RenderSettingsMixin
from .state import EnvState

DRAWER_OPEN, DRAWER_CLOSED = -0.16, 0.0  # slide joint range; OGBench's drawer task targets


class _Scene(RenderSettingsMixin, SceneEnv):
    """OGBench's scene env with fixed render settings."""


class SceneDrawerEnv(ManipEnv):
    """Scene with a cube, two buttons, a drawer and a window; the task object is the drawer (slide position, (1,)).

    Each episode starts with the drawer open or closed and targets the other end; button 0
    (the drawer lock) starts unlocked and the goal equals the start except for the drawer,
    which makes OGBench's all-objects success the drawer criterion.
    """

    name = "scene-drawer"

    def __init__(self, render_settings: RenderSettings, seed: int = 0) -> None:
        super().__init__(self._pixels_env(_Scene, "scene", render_settings), seed)

    def _sample_task_info(self, rng: np.random.Generator) -> dict[str, Any]:
        start, goal = (DRAWER_OPEN, DRAWER_CLOSED) if rng.random() < 0.5 else (DRAWER_CLOSED, DRAWER_OPEN)
        xy = rng.uniform(*self._env._object_sampling_bounds)
        scene = dict(
            block_xyzs=np.array([[xy[0], xy[1], 0.02]]),
            button_states=np.array([1, int(rng.integers(2))]),
            window_pos=float(rng.uniform(0.0, 0.2)),
        )
        return dict(task_name="drawer", init=dict(scene, drawer_pos=start), goal=dict(scene, drawer_pos=goal))

    def _object_slice(self) -> slice:
        adr = self._model.joint("drawer_slide").qposadr[0]
        return slice(adr, adr + 1)

    def set_target(self, position: np.ndarray) -> None:
        """Drawer slide target in [-0.16 (open), 0 (closed)]."""
        value = float(np.clip(np.asarray(position, dtype=np.float64).reshape(()), DRAWER_OPEN, DRAWER_CLOSED))
        self._model.site("drawer_handle_center_target").pos[1] = value
        self._env._target_drawer_pos = value  # keeps OGBench's own success flag in step with it
        mujoco.mj_kinematics(self._model, self._data)

    def target(self) -> np.ndarray:
        return np.array([self._model.site("drawer_handle_center_target").pos[1]])

    def _target_info(self) -> dict[str, Any]:
        return {
            "privileged/target_task": "drawer",
            "privileged/target_drawer_pos": self.target(),
            "privileged/target_drawer_handle_pos": self._data.site("drawer_handle_center_target").xpos.copy(),
        }

    def _oracle_classes(self) -> dict[str, type]:
        return {"markov": DrawerMarkovOracle, "plan": DrawerPlanOracle}

    def _button_states(self) -> np.ndarray:
        return np.array(self._env._cur_button_states, dtype=np.int64)

    def _set_state(self, state: EnvState) -> None:
        """Button states also set colours and the drawer/window locks (joint damping) in the model."""
        self._env.set_state(state.qpos, state.qvel, state.button_states)
