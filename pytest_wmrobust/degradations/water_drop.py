"""Water drops on the lens: fixed droplets refract, blur and darken what lies under them.

Everything geometric is built once per episode: the droplet union (its size
solved so it covers exactly the requested fraction of the frame), the
refraction map (an inverted, magnified view of each droplet's neighbourhood,
applied with cv2.remap) and the rim shading. A frame then costs one small blur,
one remap and a masked blend.
"""

from __future__ import annotations

import cv2
import numpy as np

from .condition import Condition
from .frames import check_frame_shape, scale_odd
from .params import Param
from .visual import VisualCondition, VisualEpisode

MAGNIFICATION = 2.2  # a droplet shows its neighbourhood enlarged this much, upside down
RIM_START = 0.7  # normalised radius where the darker rim begins
RIM_DARKENING = 0.45  # fraction of brightness lost at the very edge
BLUR_KERNEL = 5  # Gaussian blur inside droplets, px at 224 px


class WaterDropEpisode(VisualEpisode):
    """The droplets of one episode; ``mask`` and ``coverage`` describe where they are."""

    def __init__(self, condition: Condition, frame_shape: tuple[int, int, int], seed: int) -> None:
        height, width = frame_shape[:2]
        count, coverage = condition.params["droplets"], condition.params["coverage"]
        self.mask = np.zeros((height, width), bool)
        super().__init__(condition, frame_shape, None)
        if coverage == 0.0:
            return
        gen = np.random.default_rng(seed)
        centres = gen.uniform((0, 0), (width, height), size=(count, 2))
        sizes = gen.uniform(0.6, 1.4, size=count)
        aspects = gen.uniform(0.8, 1.25, size=count)
        ys, xs = np.mgrid[0:height, 0:width].astype(np.float32)
        # Distance of every pixel to every droplet centre in units of that droplet's size.
        dx = (xs[None] - centres[:, 0, None, None]) / (sizes * aspects)[:, None, None]
        dy = (ys[None] - centres[:, 1, None, None]) / (sizes / aspects)[:, None, None]
        dist = np.sqrt(dx**2 + dy**2)
        owner = dist.argmin(axis=0)
        nearest = dist.min(axis=0)
        # The union of droplets scaled by s covers {nearest <= s}; its quantile gives coverage exactly.
        scale = float(np.quantile(nearest, coverage))
        self.mask = nearest <= scale
        rho = np.clip(nearest / max(scale, 1e-6), 0.0, 1.0)
        cx, cy = centres[owner, 0], centres[owner, 1]
        self._map_x = (cx - (xs - cx) / MAGNIFICATION).astype(np.float32)
        self._map_y = (cy - (ys - cy) / MAGNIFICATION).astype(np.float32)
        shade = 1.0 - RIM_DARKENING * np.clip((rho - RIM_START) / (1.0 - RIM_START), 0.0, 1.0) ** 2
        self._index = np.flatnonzero(self.mask)
        self._shade = shade.reshape(-1)[self._index, None].astype(np.float32)
        self._blur = scale_odd(BLUR_KERNEL, width)
        self._op = self._drops

    @property
    def coverage(self) -> float:
        """Fraction of the frame under a droplet."""
        return float(self.mask.mean())

    def _drops(self, frame: np.ndarray, t: int) -> np.ndarray:
        soft = cv2.GaussianBlur(frame, (self._blur, self._blur), 0) if self._blur > 1 else frame
        refracted = cv2.remap(soft, self._map_x, self._map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)
        out = frame.copy()
        flat = out.reshape(-1, 3)
        flat[self._index] = np.rint(refracted.reshape(-1, 3)[self._index] * self._shade).astype(np.uint8)
        return out


class WaterDrop(VisualCondition):
    """Droplets fixed for the whole episode, covering ``coverage`` of the frame in their union."""

    specs = (
        Param("droplets", 8, 1, 32, neutral=8, doc="number of droplets", integer=True),
        Param("coverage", 0.20, 0.0, 0.6, neutral=0.0, doc="fraction of the frame covered; 0 is the identity"),
    )

    def episode(self, seed: int, frame_shape: tuple[int, int, int]) -> WaterDropEpisode:
        """Droplets for frames of ``frame_shape``, drawn once from ``seed``."""
        return WaterDropEpisode(self, check_frame_shape(frame_shape), int(seed))
