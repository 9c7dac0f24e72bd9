"""The small env interface the collector, task builder and planner loop use, over an OGBench manipspace env."""

from __future__ import annotations

import warnings
import weakref
from abc import ABC, abstractmethod
from typing import Any

import mujoco
import numpy as np

from .oracle import OracleDriver, OracleKind
from .state import EnvState

CAMERA_SIZE = 224
ACTION_DIM = 5


def _close_renderer(ogbench_env: Any) -> None:
    renderer = getattr(ogbench_env, "_renderer", None)
    if renderer is not None:
        renderer.close()
        ogbench_env._renderer = None


class ManipEnv(ABC):
    """A 224x224 RGB camera, exact state save/restore, the task object and OGBench's success criterion.

    Proprioception (``proprio()``, float32, 6 values): effector (pinch site) position x, y, z in
    metres; cos and sin of the effector yaw; OGBench's gripper opening in [0, 1] (0 = fully open,
    1 = closed).
    Frames are rendered with the env's fixed render settings after every kinematic update,
    so a restored state renders exactly like the live one.
    """

    name: str
    frame_shape = (CAMERA_SIZE, CAMERA_SIZE, 3)
    action_dim = ACTION_DIM
    proprio_dim = 6

    @staticmethod
    def _pixels_env(ogbench_type: type, env_type: str, render_settings: Any) -> Any:
        """OGBench's ``ogbench_type`` env as every task here renders it: pixels at the camera size, no info overlay."""
        return ogbench_type(
            env_type=env_type,
            ob_type="pixels",
            width=CAMERA_SIZE,
            height=CAMERA_SIZE,
            visualize_info=False,
            render_settings=render_settings,
        )

    def __init__(self, ogbench_env: Any, seed: int = 0) -> None:
        self._env = ogbench_env
        # Close the GL context before interpreter teardown (MuJoCo's own __del__ can fail then).
        self._finalizer = weakref.finalize(self, _close_renderer, ogbench_env)
        self.reset(seed)  # OGBench builds and compiles its model on the first reset
        self._model: mujoco.MjModel = ogbench_env.model
        self._data: mujoco.MjData = ogbench_env.data

    # -- episode control ---------------------------------------------------------------------

    def reset(self, seed: int) -> np.ndarray:
        """Start a seeded random episode of this env's task (start scene and target); returns the frame."""
        rng = np.random.default_rng(seed)
        task_info = self._sample_task_info(rng)
        with warnings.catch_warnings():  # OGBench's reset samples a float64 Box as float32
            warnings.filterwarnings("ignore", message=".*precision lowered by casting")
            self._env.reset(seed=int(rng.integers(2**31)), options={"task_info": task_info})
        # OGBench's reset takes two unseeded random steps before restoring the start scene; their
        # solver warm start and controls are the only residue, so clear them for determinism.
        data = self._env.data
        data.qacc_warmstart[:] = 0.0
        data.ctrl[:] = 0.0
        mujoco.mj_forward(self._env.model, data)
        return self.render()

    def get_state(self) -> EnvState:
        """The current state, enough to continue bit-identically after ``reset_to``."""
        d = self._data
        return EnvState(d.qpos, d.qvel, d.qacc_warmstart, d.time, self._button_states())

    def reset_to(self, state: EnvState) -> np.ndarray:
        """Restore a stored state exactly; returns its frame."""
        m, d = self._model, self._data
        expected = {"qpos": m.nq, "qvel": m.nv, "warmstart": m.nv, "button_states": len(self._button_states())}
        for field, size in expected.items():
            shape = getattr(state, field).shape
            if shape != (size,):
                raise ValueError(f"{self.name}: state.{field} has shape {shape}, expected ({size},)")
        self._set_state(state)
        d.qacc_warmstart[:] = state.warmstart
        d.time = float(state.time)
        mujoco.mj_forward(m, d)
        return self.render()

    def step(self, action: np.ndarray) -> np.ndarray:
        """One env step (25 physics steps of 2 ms) of a 5-D action (clipped to [-1, 1]); returns the new frame."""
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (ACTION_DIM,):
            raise ValueError(f"{self.name}: action must have shape ({ACTION_DIM},), got {action.shape}")
        if not np.all(np.isfinite(action)):
            raise ValueError(f"{self.name}: action must be finite, got {action}")
        self._env.step(np.clip(action, -1.0, 1.0))
        # mj_step leaves kinematics one substep stale; refresh so live and restored states agree.
        mujoco.mj_forward(self._model, self._data)
        return self.render()

    def render(self) -> np.ndarray:
        """uint8 224x224x3 frame of the current state from OGBench's pixel camera."""
        return self._env.render()

    def close(self) -> None:
        """Release the renderer (the GL context)."""
        self._finalizer()

    # -- observations and the task object ------------------------------------------------------

    def proprio(self) -> np.ndarray:
        """float32 (6,): effector x, y, z (m), cos yaw, sin yaw, gripper opening (0 open .. 1 closed)."""
        info = self._env.compute_ob_info()
        yaw = info["proprio/effector_yaw"]
        return np.concatenate(
            [info["proprio/effector_pos"], np.cos(yaw), np.sin(yaw), info["proprio/gripper_opening"]]
        ).astype(np.float32)

    def object_position(self, state: EnvState | None = None) -> np.ndarray:
        """Task-object position, of the current state or of ``state``."""
        qpos = self._data.qpos if state is None else state.qpos
        return np.array(qpos[self._object_slice()], dtype=np.float64)

    def terminal_error_mm(self, goal_state: EnvState) -> float:
        """Distance in mm between the current and the goal task-object position."""
        return float(np.linalg.norm(self.object_position() - self.object_position(goal_state)) * 1000.0)

    def success(self, goal_state: EnvState, tol: float = 0.04) -> bool:
        """OGBench's criterion for the task object: within ``tol`` metres of its goal position."""
        return bool(np.linalg.norm(self.object_position() - self.object_position(goal_state)) <= tol)

    # -- oracle support --------------------------------------------------------------------------

    @property
    def ogbench_env(self) -> Any:
        """The underlying OGBench env (pixel observations off: this wrapper renders)."""
        return self._env

    def oracle(
        self, noise_std: float = 0.0, rng: np.random.Generator | int = 0, kind: OracleKind = "markov"
    ) -> OracleDriver:
        """OGBench's scripted oracle for this task, moving the task object to the current target.

        ``noise_std``: Markov oracles add N(0, noise_std * (1, 1, 1, 3, 10)) to each action
        (OGBench's noisy-data recipe, then clipped); plan oracles pass it as their ``noise``.
        Make a new driver after ``set_target``.
        """
        classes = self._oracle_classes()
        if kind not in classes:
            raise ValueError(f"unknown oracle kind {kind!r}; allowed: {', '.join(classes)}")
        oracle = classes[kind](env=self._env, **({"noise": noise_std} if kind == "plan" else {}))
        rng = np.random.default_rng(rng)
        return OracleDriver(self, oracle, kind, noise_std, rng)

    def oracle_info(self) -> dict[str, Any]:
        """OGBench's info dict for the current state plus the target entries its oracles read."""
        info = self._env.compute_ob_info()
        info.update(self._target_info())
        return info

    @abstractmethod
    def set_target(self, position: np.ndarray) -> None:
        """Set where the oracle should bring the task object (same shape as ``object_position()``)."""

    @abstractmethod
    def target(self) -> np.ndarray:
        """The current oracle target of the task object."""

    # -- per-task details ----------------------------------------------------------------------

    @abstractmethod
    def _sample_task_info(self, rng: np.random.Generator) -> dict[str, Any]:
        """An OGBench ``task_info`` (start scene and goal) drawn from ``rng``."""

    @abstractmethod
    def _object_slice(self) -> slice:
        """Where the task object's position sits in qpos."""

    @abstractmethod
    def _target_info(self) -> dict[str, Any]:
        """The ``privileged/target_*`` entries OGBench's data-collection mode would add."""

    @abstractmethod
    def _oracle_classes(self) -> dict[str, type]:
        """OGBench oracle class per kind."""

    def _button_states(self) -> np.ndarray:
        return np.zeros(0, dtype=np.int64)

    def _set_state(self, state: EnvState) -> None:
        """Positions and velocities through OGBench's own ``set_state``."""
        self._env.set_state(state.qpos, state.qvel)
