"""DINOv2 ViT encoders with torch hub's key names, so a local ``dinov2_vits14`` state dict loads as DINO-WM's encoder.

DINO-WM encodes frames with a frozen DINOv2 ViT-S/14 (patch tokens, CLS
dropped) at 196 px: 14 x 14 = 196 tokens of 384 dims. This module rebuilds that
network (patch embedding, CLS token, learned position embedding resized
bicubically from its 37 x 37 training grid, LayerScale blocks, final norm) with
the hub's parameter names, checks a file against it and says what differs.
The hub download itself is not needed: pass the file you have.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

from pytest_wmrobust.wm import CheckpointError


@dataclass(frozen=True)
class DinoV2Config:
    """Shapes of a DINOv2 ViT; the defaults are ViT-S/14 as DINO-WM uses it (196 px input)."""

    image_size: int = 196
    patch: int = 14
    dim: int = 384
    depth: int = 12
    heads: int = 6
    mlp_ratio: float = 4.0
    pos_grid: int = 37  # the hub checkpoints' position grid (518 px / 14)

    @property
    def tokens(self) -> int:
        return (self.image_size // self.patch) ** 2

    def to_dict(self) -> dict:
        return asdict(self)


class _Attention(nn.Module):
    def __init__(self, dim: int, heads: int):
        super().__init__()
        self.heads = heads
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, n, d = x.shape
        q, k, v = self.qkv(x).view(b, n, 3, self.heads, d // self.heads).permute(2, 0, 3, 1, 4)
        return self.proj(F.scaled_dot_product_attention(q, k, v).transpose(1, 2).reshape(b, n, d))


class _LayerScale(nn.Module):
    def __init__(self, dim: int):
        super().__init__()
        self.gamma = nn.Parameter(torch.full((dim,), 1e-5))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.gamma


class _Mlp(nn.Module):
    def __init__(self, dim: int, hidden: int):
        super().__init__()
        self.fc1, self.fc2 = nn.Linear(dim, hidden), nn.Linear(hidden, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc2(F.gelu(self.fc1(x)))


class _Block(nn.Module):
    def __init__(self, cfg: DinoV2Config):
        super().__init__()
        self.norm1, self.norm2 = nn.LayerNorm(cfg.dim, eps=1e-6), nn.LayerNorm(cfg.dim, eps=1e-6)
        self.attn = _Attention(cfg.dim, cfg.heads)
        self.ls1, self.ls2 = _LayerScale(cfg.dim), _LayerScale(cfg.dim)
        self.mlp = _Mlp(cfg.dim, int(cfg.dim * cfg.mlp_ratio))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.ls1(self.attn(self.norm1(x)))
        return x + self.ls2(self.mlp(self.norm2(x)))


class _PatchEmbed(nn.Module):
    def __init__(self, cfg: DinoV2Config):
        super().__init__()
        self.proj = nn.Conv2d(3, cfg.dim, cfg.patch, cfg.patch)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.proj(images).flatten(2).transpose(1, 2)


class DinoV2Encoder(nn.Module):
    """(B, 3, H, W) in [-1, 1] (DINO-WM's mean = std = 0.5 normalisation) -> patch tokens (B, N, dim)."""

    def __init__(self, cfg: DinoV2Config = DinoV2Config()):
        super().__init__()
        self.cfg = cfg
        self.patch_embed = _PatchEmbed(cfg)
        self.cls_token = nn.Parameter(torch.zeros(1, 1, cfg.dim))
        self.pos_embed = nn.Parameter(torch.zeros(1, 1 + cfg.pos_grid**2, cfg.dim))
        self.mask_token = nn.Parameter(torch.zeros(1, cfg.dim))  # in the hub file; unused at inference
        self.blocks = nn.ModuleList(_Block(cfg) for _ in range(cfg.depth))
        self.norm = nn.LayerNorm(cfg.dim, eps=1e-6)

    def position(self, side: int) -> torch.Tensor:
        """Position embedding for a side x side patch grid: CLS entry, then the grid resized bicubically."""
        cls, grid = self.pos_embed[:, :1], self.pos_embed[:, 1:]
        g = self.cfg.pos_grid
        if side != g:
            grid = grid.reshape(1, g, g, -1).permute(0, 3, 1, 2)
            grid = F.interpolate(grid, size=(side, side), mode="bicubic", align_corners=False)
            grid = grid.permute(0, 2, 3, 1).reshape(1, side * side, -1)
        return torch.cat([cls, grid], 1)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        x = self.patch_embed(images)
        side = int(math.isqrt(x.shape[1]))
        x = torch.cat([self.cls_token.expand(x.shape[0], -1, -1), x], 1) + self.position(side)
        for block in self.blocks:
            x = block(x)
        return self.norm(x)[:, 1:]


def load_dinov2(path: Path, cfg: DinoV2Config = DinoV2Config(), device: str = "cpu") -> DinoV2Encoder:
    """A DINOv2 encoder from a local state dict with torch hub's ``dinov2_vits14`` key names (``weights_only``)."""
    from ..checkpoint import check_state_dict, read_blob

    state = read_blob(path, device)
    if isinstance(state, dict) and "model" in state and isinstance(state["model"], dict):
        state = state["model"]  # some exports nest the state dict
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise CheckpointError(f"{path}: expected a DINOv2 state dict (name -> tensor), found {type(state).__name__}")
    encoder = DinoV2Encoder(cfg).to(device)
    check_state_dict(path, encoder, state)
    encoder.load_state_dict(state)
    return encoder.eval()
