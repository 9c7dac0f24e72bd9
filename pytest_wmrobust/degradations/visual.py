"""The pixel-level conditions: low light, overexposure, motion blur, transient occlusion.

Each ``episode(seed, frame_shape)`` builds whatever the episode needs once
(lookup tables, kernels, occlusion schedule); ``apply(frame, t)`` is then a
single OpenCV call on the frame of env step ``t``. Inputs are never modified.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import ClassVar

import cv2
import numpy as np

from .condition import Condition
from .frames import check_frame, check_frame_shape, scale_length, scale_odd
from .params import Param

FrameOp = Callable[[np.ndarray, int], np.ndarray]


class VisualEpisode:
    """Per-episode state of a visual condition: ``apply(frame, t)`` degrades one frame."""

    def __init__(self, condition: Condition, frame_shape: tuple[int, int, int], op: FrameOp | None) -> None:
        self.condition = condition
        self.frame_shape = frame_shape
        self._op = op

    def apply(self, frame: np.ndarray, t: int) -> np.ndarray:
        """The degraded copy of ``frame`` (uint8 HxWx3) observed at env step ``t`` of the episode.

        ``t = 0`` is the start state; negative ``t`` are pre-roll frames (history before the episode starts).
        """
        check_frame(frame, self.frame_shape)
        if isinstance(t, bool) or not isinstance(t, (int, np.integer)):
            raise ValueError(f"env step t must be an integer, got {t!r}")
        if self._op is None:
            return frame.copy()
        return self._op(frame, int(t))


class VisualCondition(Condition):
    """A condition that acts on pixels only."""

    family: ClassVar[str] = "visual"

    @property
    def parts(self) -> tuple[VisualCondition, None]:
        return self, None

    def episode(self, seed: int, frame_shape: tuple[int, int, int]) -> VisualEpisode:
        """Per-episode state for frames of ``frame_shape``, drawn from ``seed``."""
        shape = check_frame_shape(frame_shape)
        return VisualEpisode(self, shape, self._build(int(seed), shape))

    def _build(self, seed: int, shape: tuple[int, int, int]) -> FrameOp | None:
        """The per-frame operation, or ``None`` at the identity setting."""
        raise NotImplementedError


def _lut_op(lut: np.ndarray) -> FrameOp:
    return lambda frame, t: cv2.LUT(frame, lut)


class LowLight(VisualCondition):
    """out = round(gain * x): darker frames with quantisation loss."""

    specs = (Param("gain", 0.20, 0.0, 1.0, neutral=1.0, doc="intensity gain; 1 is the identity"),)

    def _build(self, seed: int, shape: tuple[int, int, int]) -> FrameOp | None:
        gain = self.params["gain"]
        if gain == 1.0:
            return None
        return _lut_op(np.rint(gain * np.arange(256)).astype(np.uint8))


class Overexposure(VisualCondition):
    """out = clip(round(factor * x), 0, 255): brighter frames, highlights clipped."""

    specs = (Param("factor", 2.20, 1.0, 10.0, neutral=1.0, doc="intensity factor; 1 is the identity"),)

    def _build(self, seed: int, shape: tuple[int, int, int]) -> FrameOp | None:
        factor = self.params["factor"]
        if factor == 1.0:
            return None
        return _lut_op(np.clip(np.rint(factor * np.arange(256)), 0, 255).astype(np.uint8))


def line_kernel(length: int, angle_deg: float) -> np.ndarray:
    """Normalised line kernel of ``length`` pixels through the centre, rotated by ``angle_deg``.

    The horizontal line is rotated with bilinear interpolation (as common
    motion-blur kernels are), so oblique lines keep their length and 0 degrees
    is exactly the centred row.
    """
    kernel: np.ndarray = np.zeros((length, length), np.float32)
    kernel[(length - 1) // 2, :] = 1.0
    if angle_deg % 180.0 != 0.0:
        centre = ((length - 1) / 2, (length - 1) / 2)
        rotation = cv2.getRotationMatrix2D(centre, angle_deg, 1.0)
        kernel = cv2.warpAffine(kernel, rotation, (length, length), flags=cv2.INTER_LINEAR)
    return kernel / kernel.sum()


class MotionBlur(VisualCondition):
    """Directional blur: the line kernel through cv2.filter2D, border reflect-101."""

    specs = (
        Param(
            "kernel", 11, 1, 63, neutral=1, doc="line length in px at 224 px; 1 is the identity", integer=True, odd=True
        ),
        Param("angle", 0.0, 0.0, 180.0, neutral=0.0, doc="line direction in degrees, 0 = horizontal"),
    )

    def _build(self, seed: int, shape: tuple[int, int, int]) -> FrameOp | None:
        length = scale_odd(self.params["kernel"], shape[1])
        if length == 1:
            return None
        kernel = line_kernel(length, self.params["angle"])
        # filter2D with only the kernel's non-zero bounding box (anchor kept at the
        # full kernel's centre) is the same filter at a fraction of the cost.
        rows, cols = np.nonzero(kernel)
        top, left = rows.min(), cols.min()
        crop = np.ascontiguousarray(kernel[top : rows.max() + 1, left : cols.max() + 1])
        centre = (length - 1) // 2
        anchor = (centre - left, centre - top)
        return lambda frame, t: cv2.filter2D(frame, -1, crop, anchor=anchor, borderType=cv2.BORDER_REFLECT_101)


class OcclusionEpisode(VisualEpisode):
    """Occlusion state of one episode: which segments carry a patch, and where."""

    def __init__(self, condition: Condition, frame_shape: tuple[int, int, int], seed: int) -> None:
        super().__init__(condition, frame_shape, None if condition.params["p"] == 0.0 else self._occlude)
        height, width = frame_shape[:2]
        self.side = min(scale_length(condition.params["size"], width), height, width)
        self._seed = seed
        self._schedule: dict[int, tuple[int, int] | None] = {}

    def patch(self, t: int) -> tuple[int, int, int] | None:
        """``(top, left, side)`` of the patch over the frame at episode step ``t``, or ``None``.

        Occlusion is an event of the episode: segments start at the start state (t = 0), so the pre-roll
        (t < 0) is never occluded and the first plan's window is clean with probability 1 - p.
        """
        if t < 0:
            return None
        seg = int(t) // self.condition.params["segment"]
        if seg not in self._schedule:
            # One generator per segment: any frame, in any order, gets the same patch.
            gen = np.random.default_rng([self._seed, seg])
            on = gen.random() < self.condition.params["p"]
            height, width = self.frame_shape[:2]
            corner = (int(gen.integers(0, height - self.side + 1)), int(gen.integers(0, width - self.side + 1)))
            self._schedule[seg] = corner if on else None
        placed = self._schedule[seg]
        return None if placed is None else (*placed, self.side)

    def _occlude(self, frame: np.ndarray, t: int) -> np.ndarray:
        out = frame.copy()
        box = self.patch(t)
        if box is not None:
            top, left, side = box
            out[top : top + side, left : left + side] = 0
        return out


class TransientOcclusion(VisualCondition):
    """Black square patches: each ``segment``-step slice of the episode, from its start state on, is occluded
    with probability ``p``."""

    specs = (
        Param("size", 45, 1, 224, neutral=45, doc="patch side in px at 224 px", integer=True),
        Param("segment", 5, 1, 1000, neutral=5, doc="env steps per occlusion segment", integer=True),
        Param("p", 0.8, 0.0, 1.0, neutral=0.0, doc="probability a segment is occluded; 0 is the identity"),
    )

    def episode(self, seed: int, frame_shape: tuple[int, int, int]) -> OcclusionEpisode:
        """Per-episode occlusion schedule for frames of ``frame_shape``, drawn from ``seed``."""
        return OcclusionEpisode(self, check_frame_shape(frame_shape), int(seed))
