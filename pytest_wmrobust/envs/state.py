"""The stored simulator state of a manipulation env: everything needed to restore it bit-exactly."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields

import numpy as np


def _frozen(value: object, dtype: type) -> np.ndarray:
    array: np.ndarray = np.array(value, dtype=dtype)
    array.flags.writeable = False
    return array


@dataclass(frozen=True, eq=False)
class EnvState:
    """MuJoCo integration state plus OGBench's button states.

    ``warmstart`` (the constraint solver's starting guess) is what makes a restored state
    continue bit-identically; actuator controls are not stored because every step rewrites
    them all, and targets are not state (see ``ManipEnv.set_target``).
    """

    qpos: np.ndarray  # (nq,) joint positions
    qvel: np.ndarray  # (nv,) joint velocities
    warmstart: np.ndarray  # (nv,) qacc_warmstart
    time: np.ndarray  # () simulation time in seconds
    button_states: np.ndarray  # (num_buttons,) int; 1 = unlocked. Empty for the cube env

    def __post_init__(self) -> None:
        for f in fields(self):
            dtype = np.int64 if f.name == "button_states" else np.float64
            object.__setattr__(self, f.name, _frozen(getattr(self, f.name), dtype))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, EnvState):
            return NotImplemented
        return all(np.array_equal(getattr(self, f.name), getattr(other, f.name)) for f in fields(self))

    __hash__ = None  # type: ignore[assignment]

    def to_arrays(self, prefix: str = "") -> dict[str, np.ndarray]:
        """Arrays keyed ``prefix + field``, ready for ``np.savez``."""
        return {prefix + f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray], prefix: str = "") -> EnvState:
        """Inverse of ``to_arrays`` (also reads an opened ``.npz``)."""
        return cls(**{f.name: arrays[prefix + f.name] for f in fields(cls)})

    @classmethod
    def stack(cls, states: Sequence[EnvState], prefix: str = "") -> dict[str, np.ndarray]:
        """Many states as arrays with a leading state axis, for one compact ``.npz``."""
        return {prefix + f.name: np.stack([getattr(s, f.name) for s in states]) for f in fields(cls)}

    @classmethod
    def unstack(cls, arrays: Mapping[str, np.ndarray], prefix: str = "") -> list[EnvState]:
        """Inverse of ``stack``."""
        columns = {f.name: np.asarray(arrays[prefix + f.name]) for f in fields(cls)}
        return [cls(**{k: v[i] for k, v in columns.items()}) for i in range(len(columns["qpos"]))]
