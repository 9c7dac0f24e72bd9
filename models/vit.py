"""Transformer pieces shared by the shipped models: pre-norm blocks and masks.

Kept small and explicit so a reader can check the architecture against the
DINO-WM and LeWM papers line by line.
"""

from __future__ import annotations

from typing import Protocol, cast

import torch
import torch.nn.functional as F
from torch import nn


class Attention(nn.Module):
    """Multi-head self-attention through ``scaled_dot_product_attention``."""

    def __init__(self, dim: int, heads: int, dropout: float = 0.0) -> None:
        super().__init__()
        if dim % heads:
            raise ValueError(f"attention dim {dim} is not divisible by {heads} heads")
        self.heads = heads
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)
        self.dropout = dropout

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        q, k, v = self.split_heads(x)
        return self.attend(q, k, v, mask)

    def split_heads(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(B, N, D) -> queries, keys, values, each (B, heads, N, D / heads)."""
        b, n, d = x.shape
        q, k, v = self.qkv(x).view(b, n, 3, self.heads, d // self.heads).permute(2, 0, 3, 1, 4)
        return q, k, v

    def attend(self, q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        """Attention of ``q`` over ``k``/``v`` (as from ``split_heads``), heads merged and projected: (B, Nq, D).

        bf16 inputs on the CPU are attended in fp32: at these head sizes torch's fp32 CPU kernel is the faster one
        (and the softmax the more exact)."""
        dtype = q.dtype
        if dtype == torch.bfloat16 and q.device.type == "cpu":
            q, k, v = q.float(), k.float(), v.float()
        out = F.scaled_dot_product_attention(q, k, v, attn_mask=mask, dropout_p=self.dropout if self.training else 0.0)
        b, _, n, _ = out.shape
        return self.proj(out.transpose(1, 2).reshape(b, n, -1).to(dtype))


Modulation = tuple[torch.Tensor, ...] | None  # a conditioned block's shifts, scales and gates, per token


class Block(nn.Module):
    """Pre-norm transformer block: x + attn(norm(x)), then x + mlp(norm(x))."""

    def __init__(self, dim: int, heads: int, mlp_ratio: float = 4.0, dropout: float = 0.0) -> None:
        super().__init__()
        hidden = int(dim * mlp_ratio)
        self.norm1 = nn.LayerNorm(dim)
        self.attn = Attention(dim, heads, dropout)
        self.norm2 = nn.LayerNorm(dim)
        self.mlp = nn.Sequential(nn.Linear(dim, hidden), nn.GELU(), nn.Dropout(dropout), nn.Linear(hidden, dim))

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        return self.finish(x, self.attn(self.attn_input(x, None)[0], mask), None)

    def attn_input(self, x: torch.Tensor, cond: torch.Tensor | None) -> tuple[torch.Tensor, Modulation]:
        """What attention reads, and what ``finish`` needs again (nothing: this block is not conditioned)."""
        return self.norm1(x), None

    def finish(self, x: torch.Tensor, attended: torch.Tensor, modulation: Modulation) -> torch.Tensor:
        """The residual after attention, then the MLP's."""
        x = x + attended
        return x + self.mlp(self.norm2(x))


class PatchViT(nn.Module):
    """The ViT trunk both shipped encoders share: patch embedding, learned positions (and a CLS token), pre-norm
    blocks, a final norm. Subclasses add their heads; the attribute names are the checkpoints' key names."""

    def __init__(self, image_size: int, patch: int, dim: int, depth: int, heads: int, cls: bool = False) -> None:
        super().__init__()
        self.patch = patch
        self.embed = nn.Linear(3 * patch * patch, dim)
        if cls:
            self.cls = nn.Parameter(torch.zeros(1, 1, dim))
        self.pos = nn.Parameter(torch.randn(1, (image_size // patch) ** 2 + cls, dim) * 0.02)
        self.blocks = nn.ModuleList(Block(dim, heads) for _ in range(depth))
        self.norm = nn.LayerNorm(dim)

    def tokens(self, images: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) in [-1, 1] -> (B, [1 +] N, dim): embedded patches (after the CLS token) plus positions."""
        x = self.embed(patchify(images, self.patch))
        if hasattr(self, "cls"):
            x = torch.cat([self.cls.expand(x.shape[0], -1, -1), x], 1)
        return x + self.pos

    def trunk(self, x: torch.Tensor) -> torch.Tensor:
        """Tokens through every block and the final norm."""
        for block in self.blocks:
            x = block(x)
        return self.norm(x)


class FrameBlock(Protocol):
    """A block that ``last_frame`` can run in parts: :class:`Block` and LeWM's conditioned block."""

    attn: Attention

    def attn_input(self, x: torch.Tensor, cond: torch.Tensor | None) -> tuple[torch.Tensor, Modulation]: ...

    def finish(self, x: torch.Tensor, attended: torch.Tensor, modulation: Modulation) -> torch.Tensor: ...


def last_frame(
    blocks: nn.ModuleList,
    shared: torch.Tensor,
    own: torch.Tensor,
    tokens: int,
    shared_cond: torch.Tensor | None = None,
    own_cond: torch.Tensor | None = None,
) -> torch.Tensor:
    """The last frame's output of frame-causal ``blocks`` over the frames ``shared`` then ``own``: (B, tokens, D).

    ``shared`` (1, S x tokens, D) holds the leading frames every batch entry has in common (S may be 0), ``own``
    (B, R x tokens, D) the rest, R >= 1. The same numbers as running the blocks over the whole sequence with
    :func:`frame_causal_mask` and keeping the last frame, without the work that answer does not need: frame
    causality means the shared frames never see the others, so they run once for the whole batch, and the last
    block computes its queries, residuals and MLP for the last frame only.
    """
    frame_blocks = [cast(FrameBlock, block) for block in blocks]
    s, r = shared.shape[1] // tokens, own.shape[1] // tokens
    causal = frame_causal_mask(s + r, tokens).to(own.device)
    own_mask = None if r == 1 else causal[s * tokens :]  # the own frames' rows: every shared frame, own ones causally
    shared_mask = None if s <= 1 else causal[: s * tokens, : s * tokens]
    b = own.shape[0]
    for i, block in enumerate(frame_blocks):
        h, mod = block.attn_input(own, own_cond)
        q, k, v = block.attn.split_heads(h)
        if s:
            hs, mod_s = block.attn_input(shared, shared_cond)
            qs, ks, vs = block.attn.split_heads(hs)
            k, v = torch.cat([ks.expand(b, -1, -1, -1), k], 2), torch.cat([vs.expand(b, -1, -1, -1), v], 2)
            if i + 1 < len(blocks):
                shared = block.finish(shared, block.attn.attend(qs, ks, vs, shared_mask), mod_s)
        mask = own_mask
        if i + 1 == len(blocks):  # the last block: the last frame's queries only, which see every frame
            q, own, mask = q[:, :, -tokens:], own[:, -tokens:], None
            mod = None if mod is None else tuple(m[:, -tokens:] for m in mod)
        own = block.finish(own, block.attn.attend(q, k, v, mask), mod)
    return own


def frame_causal_mask(frames: int, tokens: int) -> torch.Tensor:
    """Boolean (frames*tokens)^2 mask: a token sees every token of its own and earlier frames."""
    frame_of = torch.arange(frames).repeat_interleave(tokens)
    return frame_of[:, None] >= frame_of[None, :]


def patchify(images: torch.Tensor, patch: int) -> torch.Tensor:
    """(B, 3, H, W) -> (B, H/p * W/p, 3*p*p), row-major patches."""
    b, c, h, w = images.shape
    x = images.view(b, c, h // patch, patch, w // patch, patch)
    return x.permute(0, 2, 4, 1, 3, 5).reshape(b, (h // patch) * (w // patch), c * patch * patch)
