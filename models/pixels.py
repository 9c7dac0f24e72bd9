"""Camera frames to model input, after sensing: the shipped models' area resize and [-1, 1] scaling, and
DINO-WM's own pipeline for official DINO-WM runs (the shipped models keep theirs, recorded in their checkpoints)."""

from __future__ import annotations

import cv2
import numpy as np
import torch
import torch.nn.functional as F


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


def resize_short_edge(images: torch.Tensor, size: int) -> torch.Tensor:
    """torchvision's ``Resize(size)`` of float (N, 3, h, w): the shorter edge to ``size``, bilinear with antialias."""
    h, w = images.shape[-2:]
    short, long = (w, h) if w <= h else (h, w)
    new_short, new_long = size, int(size * long / short)
    out = [new_long, new_short] if w <= h else [new_short, new_long]
    if out == [h, w]:
        return images  # torchvision returns the input itself
    return F.interpolate(images, size=out, mode="bilinear", align_corners=False, antialias=True)


def center_crop(images: torch.Tensor, size: int) -> torch.Tensor:
    """torchvision's ``CenterCrop(size)`` of (N, 3, h, w) with h, w >= size."""
    h, w = images.shape[-2:]
    top, left = round((h - size) / 2.0), round((w - size) / 2.0)
    return images[..., top : top + size, left : left + size]


def dinowm_images(
    frames: np.ndarray, img_size: int, encoder_size: int, device: torch.device | str = "cpu"
) -> torch.Tensor:
    """uint8 (..., h, w, 3) -> (prod(...), 3, encoder_size, encoder_size) as DINO-WM feeds its encoder.

    DINO-WM's dataset transform (``x / 255``, ``Resize(img_size)``, ``CenterCrop(img_size)``,
    ``Normalize(0.5, 0.5)``), then its world model's ``Resize(encoder_size)``: floats, bilinear with antialias.
    """
    flat = np.ascontiguousarray(np.asarray(frames).reshape(-1, *frames.shape[-3:]))
    x = torch.from_numpy(flat).to(device).permute(0, 3, 1, 2) / 255.0
    x = (center_crop(resize_short_edge(x, img_size), img_size) - 0.5) / 0.5
    return resize_short_edge(x, encoder_size)
