"""A third-party package for the extension tests: one condition and one model, added by name.

Installed for a test by writing a ``dist-info`` folder whose ``entry_points.txt`` names them (see
``tests/test_extension.py``); nothing in the plugin imports it otherwise.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from pytest_wmrobust.degradations import Param, VisualCondition


class Invert(VisualCondition):
    """A user's visual condition: blend each frame with its negative by ``amount``."""

    specs = (Param("amount", 1.0, 0.0, 1.0, neutral=0.0, doc="weight of the inverted frame"),)

    def _build(self, seed: int, shape: tuple[int, int, int]):
        amount = self.params["amount"]
        if amount == 0:
            return None
        return lambda frame, t: np.round(frame * (1 - amount) + (255 - frame) * amount).astype(np.uint8)


def small_dinowm(env: str, checkpoint=None, device: str = "cpu"):
    """A user's model factory: the shipped DINO-WM loader, on the weights ``WMROBUST_TEST_CHECKPOINT`` names."""
    from pytest_wmrobust.models.dinowm import load

    return load(env, checkpoint or Path(os.environ["WMROBUST_TEST_CHECKPOINT"]), device)
