"""Camera frames to model input: the resize and [-1, 1] scaling every shipped model applies after sensing."""

from __future__ import annotations

import cv2
import numpy as np
import torch


def resize_frames(frames: np.ndarray, size: int) -> np.ndarray:
    """(..., h, w, 3) uint8 camera frames -> (..., size, size, 3) by area averaging."""
    flat = frames.reshape(-1, *frames.shape[-3:])
    if flat.shape[1:3] == (size, size):
        return frames
    out = np.stack([cv2.resize(f, (size, size), interpolation=cv2.INTER_AREA) for f in flat])
    return out.reshape(*frames.shape[:-3], size, size, 3)


def check_frames(name: str, frames: np.ndarray) -> np.ndarray:
    """``frames`` as an array, or ``ValueError`` unless uint8 (B, T, H, W, 3)."""
    frames = np.asarray(frames)
    if frames.ndim != 5 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
        raise ValueError(f"{name}.encode expects uint8 frames (B, T, H, W, 3), got {frames.dtype} {frames.shape}")
    return frames


def to_images(frames: np.ndarray, size: int, device: torch.device | str = "cpu") -> torch.Tensor:
    """uint8 (..., h, w, 3) -> float (prod(...), 3, size, size) in [-1, 1] on ``device``."""
    small = resize_frames(np.asarray(frames), size)
    x = torch.from_numpy(np.ascontiguousarray(small.reshape(-1, *small.shape[-3:]))).to(device)
    return x.permute(0, 3, 1, 2).float().div_(127.5).sub_(1.0)
