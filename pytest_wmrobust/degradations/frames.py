"""Checks on camera frames: every operator takes and returns uint8 HxWx3."""

from __future__ import annotations

import numpy as np


def check_frame(frame: object, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """Return ``frame`` if it is a uint8 HxWx3 array (of ``shape`` when given), else raise ``ValueError``."""
    if not isinstance(frame, np.ndarray):
        raise ValueError(f"frame must be a numpy array of uint8 HxWx3, got {type(frame).__name__}")
    if frame.ndim != 3 or frame.shape[2] != 3:
        raise ValueError(f"frame must have shape HxWx3 (RGB), got shape {frame.shape}")
    if frame.dtype != np.uint8:
        raise ValueError(f"frame dtype must be uint8, got {frame.dtype}")
    if shape is not None and frame.shape != tuple(shape):
        raise ValueError(f"frame shape {frame.shape} differs from the episode's frame shape {tuple(shape)}")
    return frame


def check_frame_shape(frame_shape: object) -> tuple[int, int, int]:
    """Validate an episode's frame shape ``(H, W, 3)`` and return it as a tuple."""
    try:
        shape = tuple(int(s) for s in frame_shape)  # type: ignore[attr-defined]  # not iterable: the TypeError below
    except TypeError:
        raise ValueError(f"frame_shape must be (H, W, 3), got {frame_shape!r}") from None
    if len(shape) != 3 or shape[2] != 3 or shape[0] < 1 or shape[1] < 1:
        raise ValueError(f"frame_shape must be (H, W, 3) with H, W >= 1, got {frame_shape!r}")
    return shape[0], shape[1], shape[2]


def scale_length(length: float, width: int) -> int:
    """A spatial length defined at 224 px, scaled to ``width`` and rounded (at least 1)."""
    return max(1, round(length * width / 224))


def scale_odd(kernel: int, width: int) -> int:
    """A kernel size defined at 224 px, scaled to ``width``: nearest odd integer, at least 1."""
    scaled = kernel * width / 224
    odd = 2 * int(np.floor(scaled / 2)) + 1  # odd integer just above floor-even
    candidates = (odd - 2, odd, odd + 2)
    return max(1, min(candidates, key=lambda k: (abs(k - scaled), k)))
