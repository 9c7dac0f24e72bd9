"""``cube``: OGBench's visual single-cube env; the task is moving the cube to a target position."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from ogbench.manipspace import lie
from ogbench.manipspace.envs.cube_env import CubeEnv as _OGBenchCubeEnv
from ogbench.manipspace.oracles.markov.cube_markov import CubeMarkovOracle
from ogbench.manipspace.oracles.plan.cube_plan import CubePlanOracle

from .manip_env import ManipEnv
from .render_settings import RenderSettings, RenderSettingsMixin

CUBE_REST_Z = 0.02  # cube centre height when resting on the table


class _Cube(RenderSettingsMixin, _OGBenchCubeEnv):
    """OGBench's cube env with fixed render settings."""


class CubeEnv(ManipEnv):
    """One cube on the table; the task object is the cube (centre x, y, z in metres, (3,)).

    Each episode places the cube and its (invisible) target uniformly in OGBench's sampling areas.
    """

    name = "cube"

    def __init__(self, render_settings: RenderSettings, seed: int = 0) -> None:
        super().__init__(self._pixels_env(_Cube, "single", render_settings), seed)

    def _sample_task_info(self, rng: np.random.Generator) -> dict[str, Any]:
        init = rng.uniform(*self._env._object_sampling_bounds)
        goal = rng.uniform(*self._env._target_sampling_bounds)
        return dict(
            task_name="cube",
            init_xyzs=np.array([[init[0], init[1], CUBE_REST_Z]]),
            goal_xyzs=np.array([[goal[0], goal[1], CUBE_REST_Z]]),
        )

    def _object_slice(self) -> slice:
        adr = self._model.joint("object_joint_0").qposadr[0]
        return slice(adr, adr + 3)

    def _target_mocap(self) -> int:
        return int(self._model.body("object_target_0").mocapid[0])

    def set_target(self, position: np.ndarray) -> None:
        """Cube target centre (x, y, z) in metres."""
        self._data.mocap_pos[self._target_mocap()] = np.asarray(position, dtype=np.float64).reshape(3)
        mujoco.mj_kinematics(self._model, self._data)

    def target(self) -> np.ndarray:
        return self._data.mocap_pos[self._target_mocap()].copy()

    def _target_info(self) -> dict[str, Any]:
        quat = self._data.mocap_quat[self._target_mocap()]
        return {
            "privileged/target_task": "cube",
            "privileged/target_block": 0,
            "privileged/target_block_pos": self.target(),
            "privileged/target_block_yaw": np.array([lie.SO3(wxyz=quat).compute_yaw_radians()]),
        }

    def _oracle_classes(self) -> dict[str, type]:
        return {"markov": CubeMarkovOracle, "plan": CubePlanOracle}
