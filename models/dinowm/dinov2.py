"""DINOv2 ViT encoders with torch hub's key names, so a hub ``dinov2_vit*14`` state dict loads as DINO-WM's encoder.

DINO-WM encodes frames with a frozen DINOv2 ViT-S/14 (patch tokens, CLS
dropped) at 196 px: 14 x 14 = 196 tokens of 384 dims. This module rebuilds that
network (patch embedding, CLS token, learned position embedding, LayerScale
blocks, final norm) with the hub's parameter names, reads its shapes off a file,
checks the file against it and says what differs. The position embedding is
resized as the hub's models do it (``interpolate_pos_encoding``: bicubic with
``scale_factor = (side + 0.1) / grid``, no antialias). The hub download itself is
not needed: pass the file you have.
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

from pytest_wmrobust.wm import CheckpointError

UNSUPPORTED = (
    (r"register_tokens", "registers (the dinov2_vit*14_reg models)"),
    (r"blocks\.\d+\.mlp\.w12\.weight", "a SwiGLU feed-forward (dinov2_vitg14)"),
    (r"blocks\.\d+\.\d+\..*", "chunked blocks (block_chunks > 0)"),
)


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
    interpolate_offset: float = 0.1  # the hub's backbones without registers (hub/backbones.py)
    interpolate_antialias: bool = False

    @property
    def tokens(self) -> int:
        return (self.image_size // self.patch) ** 2

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_state_dict(cls, path: Path, state: dict[str, torch.Tensor]) -> DinoV2Config:
        """The shapes of a hub-layout state dict; ``CheckpointError`` naming a layout this encoder does not have.

        Heads are not in the file: every DINOv2 hub backbone (ViT-S/B/L/g) has 64-dim heads, so heads = dim / 64.
        """
        found = sorted({what for k in state for pattern, what in UNSUPPORTED if re.fullmatch(pattern, k)})
        found += [
            f"no {k}" for k in ("patch_embed.proj.weight", "pos_embed", "blocks.0.mlp.fc1.weight") if k not in state
        ]
        if found:
            raise CheckpointError(
                f"{path}: not a DINOv2 layout this encoder reads (the hub's dinov2_vits14, vitb14, "
                f"vitl14): {'; '.join(found)}"
            )
        dim, _, patch, _ = state["patch_embed.proj.weight"].shape
        grid = math.isqrt(state["pos_embed"].shape[1] - 1)
        depth = len({k.split(".")[1] for k in state if k.startswith("blocks.")})
        problems = []
        if dim % 64:
            problems.append(f"width {dim} is not a multiple of the hub's 64-dim heads")
        if grid * grid != state["pos_embed"].shape[1] - 1:
            problems.append(f"pos_embed has {state['pos_embed'].shape[1] - 1} grid positions, not a square")
        if problems:
            raise CheckpointError(f"{path}: not a DINOv2 hub backbone: {'; '.join(problems)}")
        return cls(
            image_size=grid * patch,
            patch=patch,
            dim=dim,
            depth=depth,
            heads=dim // 64,
            mlp_ratio=state["blocks.0.mlp.fc1.weight"].shape[0] / dim,
            pos_grid=grid,
        )


class _Attention(nn.Module):
    def __init__(self, dim: int, heads: int) -> None:
        super().__init__()
        self.heads = heads
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, n, d = x.shape
        q, k, v = self.qkv(x).view(b, n, 3, self.heads, d // self.heads).permute(2, 0, 3, 1, 4)
        return self.proj(F.scaled_dot_product_attention(q, k, v).transpose(1, 2).reshape(b, n, d))


class _LayerScale(nn.Module):
    def __init__(self, dim: int) -> None:
        super().__init__()
        self.gamma = nn.Parameter(torch.full((dim,), 1e-5))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.gamma


class _Mlp(nn.Module):
    def __init__(self, dim: int, hidden: int) -> None:
        super().__init__()
        self.fc1, self.fc2 = nn.Linear(dim, hidden), nn.Linear(hidden, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc2(F.gelu(self.fc1(x)))


class _Block(nn.Module):
    def __init__(self, cfg: DinoV2Config) -> None:
        super().__init__()
        self.norm1, self.norm2 = nn.LayerNorm(cfg.dim, eps=1e-6), nn.LayerNorm(cfg.dim, eps=1e-6)
        self.attn = _Attention(cfg.dim, cfg.heads)
        self.ls1, self.ls2 = _LayerScale(cfg.dim), _LayerScale(cfg.dim)
        self.mlp = _Mlp(cfg.dim, int(cfg.dim * cfg.mlp_ratio))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.ls1(self.attn(self.norm1(x)))
        return x + self.ls2(self.mlp(self.norm2(x)))


class _PatchEmbed(nn.Module):
    def __init__(self, cfg: DinoV2Config) -> None:
        super().__init__()
        self.proj = nn.Conv2d(3, cfg.dim, cfg.patch, cfg.patch)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.proj(images).flatten(2).transpose(1, 2)


class DinoV2Encoder(nn.Module):
    """(B, 3, H, W) in [-1, 1] (DINO-WM's mean = std = 0.5 normalisation) -> patch tokens (B, N, dim)."""

    def __init__(self, cfg: DinoV2Config = DinoV2Config()) -> None:
        super().__init__()
        self.cfg = cfg
        self.patch_embed = _PatchEmbed(cfg)
        self.cls_token = nn.Parameter(torch.zeros(1, 1, cfg.dim))
        self.pos_embed = nn.Parameter(torch.zeros(1, 1 + cfg.pos_grid**2, cfg.dim))
        self.mask_token = nn.Parameter(torch.zeros(1, cfg.dim))  # in the hub file; unused at inference
        self.blocks = nn.ModuleList(_Block(cfg) for _ in range(cfg.depth))
        self.norm = nn.LayerNorm(cfg.dim, eps=1e-6)

    def position(self, side: int) -> torch.Tensor:
        """Position embedding for a side x side patch grid, as the hub's ``interpolate_pos_encoding`` makes it."""
        g, off = self.cfg.pos_grid, self.cfg.interpolate_offset
        if side == g:
            return self.pos_embed
        pos = self.pos_embed.float()
        grid = pos[:, 1:].reshape(1, g, g, -1).permute(0, 3, 1, 2)
        size = {"scale_factor": ((side + off) / g, (side + off) / g)} if off else {"size": (side, side)}
        grid = F.interpolate(grid, mode="bicubic", antialias=self.cfg.interpolate_antialias, **size)
        if grid.shape[-2:] != (side, side):
            raise ValueError(f"position grid {g} resized to {tuple(grid.shape[-2:])}, expected {side} x {side}")
        return torch.cat([pos[:, :1], grid.permute(0, 2, 3, 1).reshape(1, side * side, -1)], 1).to(self.pos_embed.dtype)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        x = self.patch_embed(images)
        side = math.isqrt(x.shape[1])
        x = torch.cat([self.cls_token.expand(x.shape[0], -1, -1), x], 1) + self.position(side)
        for block in self.blocks:
            x = block(x)
        return self.norm(x)[:, 1:]


def load_dinov2(path: Path, cfg: DinoV2Config | None = None, device: str = "cpu") -> DinoV2Encoder:
    """A DINOv2 encoder from a local state dict with torch hub's key names (``weights_only``); shapes read off it
    unless ``cfg`` gives them."""
    from ..checkpoint import check_state_dict, read_blob

    state = read_blob(path, device)
    if isinstance(state, dict) and "model" in state and isinstance(state["model"], dict):
        state = state["model"]  # some exports nest the state dict
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise CheckpointError(f"{path}: expected a DINOv2 state dict (name -> tensor), found {type(state).__name__}")
    cfg = cfg if cfg is not None else DinoV2Config.from_state_dict(path, state)
    encoder = DinoV2Encoder(cfg).to(device)
    check_state_dict(path, encoder, state)
    encoder.load_state_dict(state)
    return encoder.eval()
