"""LeWM at CPU size: ViT encoder with a CLS token and a BatchNorm projector, AdaLN-zero predictor, SIGReg.

As in LeWM (LeWorldModel): one embedding per frame (the CLS token through a
BatchNorm1d MLP projector); a transformer predictor over a 3-frame history,
causal over frames, conditioned on each frame's action block by adaptive
layer norm with zero-initialised gates (AdaLN-zero); trained end to end on
next-embedding MSE + ``sigreg_weight`` x SIGReg, which keeps the embeddings
close to an isotropic Gaussian instead of a stop-gradient or EMA target.
What differs is size (64 px input, 16 patches, 64-d embeddings).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn

from ..vit import Attention, Modulation, PatchViT, frame_causal_mask, last_frame


@dataclass(frozen=True)
class LeWMConfig:
    """Every shape of the model; stored in checkpoints and checked on load."""

    image_size: int = 64
    patch: int = 16
    encoder_dim: int = 96
    encoder_depth: int = 4
    encoder_heads: int = 4
    projector_hidden: int = 256
    embed_dim: int = 64
    action_dim: int = 25  # frameskip x env action (5 x 5)
    predictor_dim: int = 128
    predictor_depth: int = 4
    predictor_heads: int = 4
    predictor_mlp: float = 4.0
    dropout: float = 0.1
    history: int = 3
    frameskip: int = 5
    sigreg_weight: float = 0.1
    sigreg_directions: int = 256

    @property
    def tokens(self) -> int:
        return (self.image_size // self.patch) ** 2

    @property
    def latent_size(self) -> int:
        return self.embed_dim

    def to_dict(self) -> dict:
        return asdict(self)


class Encoder(PatchViT):
    """ViT over patches plus a CLS token; the CLS output through a BatchNorm1d projector is the frame's embedding."""

    def __init__(self, cfg: LeWMConfig) -> None:
        super().__init__(cfg.image_size, cfg.patch, cfg.encoder_dim, cfg.encoder_depth, cfg.encoder_heads, cls=True)
        self.cfg = cfg
        self.projector = nn.Sequential(
            nn.Linear(cfg.encoder_dim, cfg.projector_hidden),
            nn.BatchNorm1d(cfg.projector_hidden),
            nn.GELU(),
            nn.Linear(cfg.projector_hidden, cfg.embed_dim),
        )

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) in [-1, 1] -> (B, embed_dim)."""
        return self.projector(self.trunk(self.tokens(images))[:, 0])


class AdaLNBlock(nn.Module):
    """Transformer block whose norms are shifted, scaled and gated by the condition; gates start at zero."""

    def __init__(self, dim: int, heads: int, mlp_ratio: float, dropout: float) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, elementwise_affine=False)
        self.attn = Attention(dim, heads, dropout)
        self.norm2 = nn.LayerNorm(dim, elementwise_affine=False)
        hidden = int(dim * mlp_ratio)
        self.mlp = nn.Sequential(nn.Linear(dim, hidden), nn.GELU(), nn.Dropout(dropout), nn.Linear(hidden, dim))
        gates = nn.Linear(dim, 6 * dim)
        self.modulation = nn.Sequential(nn.SiLU(), gates)
        nn.init.zeros_(gates.weight)
        nn.init.zeros_(gates.bias)

    def forward(self, x: torch.Tensor, cond: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        h, modulation = self.attn_input(x, cond)
        return self.finish(x, self.attn(h, mask), modulation)

    def attn_input(self, x: torch.Tensor, cond: torch.Tensor | None) -> tuple[torch.Tensor, Modulation]:
        """What attention reads (the shifted and scaled norm), and the gates and MLP modulation ``finish`` needs."""
        assert cond is not None, "a conditioned block needs its condition"
        shift1, scale1, gate1, shift2, scale2, gate2 = self.modulation(cond).chunk(6, -1)
        return self.norm1(x) * (1 + scale1) + shift1, (gate1, shift2, scale2, gate2)

    def finish(self, x: torch.Tensor, attended: torch.Tensor, modulation: Modulation) -> torch.Tensor:
        """The gated residual after attention, then the modulated, gated MLP's."""
        assert modulation is not None
        gate1, shift2, scale2, gate2 = modulation
        x = x + gate1 * attended
        return x + gate2 * self.mlp(self.norm2(x) * (1 + scale2) + shift2)


class Predictor(nn.Module):
    """Embeddings of frames 0..T-1 and their action blocks -> predicted embeddings of frames 1..T (causal)."""

    mask: torch.Tensor  # a buffer (register_buffer)

    def __init__(self, cfg: LeWMConfig) -> None:
        super().__init__()
        self.cfg = cfg
        dim = cfg.predictor_dim
        self.inp = nn.Linear(cfg.embed_dim, dim)
        self.action_encoder = nn.Sequential(nn.Linear(cfg.action_dim, dim), nn.SiLU(), nn.Linear(dim, dim))
        self.pos = nn.Parameter(torch.randn(1, cfg.history, dim) * 0.02)
        self.blocks = nn.ModuleList(
            AdaLNBlock(dim, cfg.predictor_heads, cfg.predictor_mlp, cfg.dropout) for _ in range(cfg.predictor_depth)
        )
        self.norm = nn.LayerNorm(dim)
        self.out = nn.Linear(dim, cfg.embed_dim)
        self.register_buffer("mask", frame_causal_mask(cfg.history, 1), persistent=False)

    def forward(self, embeddings: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """embeddings (B, T, D), actions (B, T, A) -> (B, T, D), entry t predicting frame t+1."""
        t = embeddings.shape[1]
        x = self.inp(embeddings) + self.pos[:, :t]
        cond = self.action_encoder(actions)
        mask = self.mask[:t, :t]
        for block in self.blocks:
            x = block(x, cond, mask)
        return self.out(self.norm(x))

    def next_embedding(self, embeddings: torch.Tensor, actions: torch.Tensor, shared: int) -> torch.Tensor:
        """``forward(...)[:, -1]`` computed as :func:`~models.vit.last_frame` does, the first ``shared`` frames
        being the same for every batch entry (entry 0 is read): (B, D)."""
        t = embeddings.shape[1]
        pos = self.pos[:, :t]
        shared_x = self.inp(embeddings[:1, :shared]) + pos[:, :shared]
        own_x = self.inp(embeddings[:, shared:]) + pos[:, shared:]
        cond_s, cond_o = self.action_encoder(actions[:1, :shared]), self.action_encoder(actions[:, shared:])
        return self.out(self.norm(last_frame(self.blocks, shared_x, own_x, 1, cond_s, cond_o)))[:, -1]


def sigreg(z: torch.Tensor, directions: int, generator: torch.Generator | None = None, knots: int = 17) -> torch.Tensor:
    """SIGReg: mean over random unit directions of the Epps-Pulley statistic of ``z`` (N, D) projected on them.

    The statistic is N times the Gaussian-weighted squared distance between the projections' empirical
    characteristic function and the standard normal's, integrated over t in [-3, 3] (symmetric, so 2x [0, 3]).
    It is zero in expectation for N(0, I) embeddings and grows with any departure, collapse included. Computed in
    fp32 under any autocast: characteristic functions of bf16 projections are too coarse to train on.
    """
    with torch.autocast(z.device.type, enabled=False):
        return _sigreg(z.float(), directions, generator, knots)


def _sigreg(z: torch.Tensor, directions: int, generator: torch.Generator | None, knots: int) -> torch.Tensor:
    n, d = z.shape
    a = torch.randn(d, directions, generator=generator).to(z)
    projections = z @ (a / a.norm(dim=0, keepdim=True))  # (N, M)
    t = torch.linspace(0.0, 3.0, knots, device=z.device, dtype=z.dtype)
    normal_cf = torch.exp(-0.5 * t**2)
    xt = projections[..., None] * t  # (N, M, K)
    err = (xt.cos().mean(0) - normal_cf) ** 2 + xt.sin().mean(0) ** 2  # (M, K)
    statistic = 2.0 * torch.trapezoid(err * normal_cf, t, dim=-1) * n
    return statistic.mean()
