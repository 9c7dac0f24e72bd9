"""Driving OGBench's scripted oracles (``ogbench.manipspace.oracles``) on a ManipEnv, seeded.

OGBench's own data generation resets an oracle with ``oracle.reset(ob, info)`` and then asks
``oracle.select_action(ob, info)`` once per env step, where ``info`` carries proprioception,
privileged object poses and the current target; ``oracle.done`` turns true when the motion
(and the move away from the object) is finished. Markov oracles are closed-loop (OGBench
adds Gaussian action noise for its "noisy" datasets); plan oracles follow a keyframe plan
with temporally correlated noise built in (its "play" datasets). The oracles draw from
numpy's global RNG when they reset, so each reset runs under a seed taken from the caller's
generator and the global state is put back afterwards.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

if TYPE_CHECKING:
    from .manip_env import ManipEnv

OracleKind = Literal["markov", "plan"]
# Per-dimension scale of OGBench's Markov action noise: (dx, dy, dz, dyaw, gripper).
MARKOV_NOISE_SCALE = np.array([1.0, 1.0, 1.0, 3.0, 10.0])


@contextlib.contextmanager
def global_numpy_seed(seed: int) -> Iterator[None]:
    """Seed numpy's global RNG for the block, then restore its previous state."""
    saved = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(saved)


class OracleDriver:
    """One oracle motion toward the env's current target: call ``act()`` before each ``env.step``."""

    def __init__(
        self, env: ManipEnv, oracle: Any, kind: OracleKind, noise_std: float, rng: np.random.Generator
    ) -> None:
        self._env = env
        self._oracle = oracle
        self._kind = kind
        self._noise = noise_std * MARKOV_NOISE_SCALE if kind == "markov" else None
        self._rng = rng
        with global_numpy_seed(int(rng.integers(2**32))):
            oracle.reset(None, env.oracle_info())

    @property
    def done(self) -> bool:
        """True once the oracle has finished its motion (or hit its step cap)."""
        return bool(self._oracle.done)

    def act(self) -> np.ndarray:
        """The next 5-D action in [-1, 1] for the env's current state."""
        action = np.asarray(self._oracle.select_action(None, self._env.oracle_info()), dtype=np.float64)
        if self._noise is not None and self._noise.any():
            action = action + self._rng.normal(0.0, self._noise)
        return np.clip(action, -1.0, 1.0)
