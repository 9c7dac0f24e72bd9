"""DINO-WM at CPU size: a frozen patch-token ViT encoder and a frame-causal ViT predictor.

As in DINO-WM: the encoder gives patch tokens (no CLS) and is frozen while the
predictor trains; action and proprioception embeddings are concatenated onto
every patch token; the predictor attends frame-causally over a 3-frame history
and predicts the next frame's tokens; the planning cost is the MSE over patch
latents plus ``alpha`` times the proprioception MSE. What differs is size
(64 px input, 16 tokens) and the encoder's origin: it is pretrained here, on
the project's own frames, as a masked autoencoder instead of DINOv2.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import torch
import torch.nn.functional as F
from torch import nn

from ..vit import Block, PatchViT, frame_causal_mask, last_frame, patchify

if TYPE_CHECKING:
    from .dinov2 import DinoV2Encoder


@dataclass(frozen=True)
class DinoWMConfig:
    """Every shape of the model; stored in checkpoints and checked on load."""

    image_size: int = 64
    patch: int = 16
    encoder_dim: int = 96
    encoder_depth: int = 4
    encoder_heads: int = 4
    token_dim: int = 32  # patch latent size the predictor and the cost see
    action_dim: int = 25  # frameskip x env action (5 x 5)
    proprio_dim: int = 9
    action_emb: int = 8
    proprio_emb: int = 8
    predictor_depth: int = 3
    predictor_heads: int = 4
    predictor_mlp: float = 4.0
    dropout: float = 0.0  # DINO-WM uses 0.1; on this CPU dropout alone costs a quarter of a training step
    history: int = 3
    frameskip: int = 5
    alpha: float = 1.0  # weight of the proprioception term in the cost
    encoder: str = "mae"  # "mae": pretrained here; "dinov2": DINOv2 weights a user supplies (token_dim = encoder_dim)

    def __post_init__(self) -> None:
        if self.encoder not in ENCODERS:
            raise ValueError(f"unknown dinowm encoder {self.encoder!r}; allowed: {', '.join(ENCODERS)}")
        if self.encoder == "dinov2" and self.token_dim != self.encoder_dim:
            raise ValueError(
                f"a dinov2 encoder gives its raw patch tokens: token_dim ({self.token_dim}) must equal "
                f"encoder_dim ({self.encoder_dim})"
            )

    @property
    def tokens(self) -> int:
        return (self.image_size // self.patch) ** 2

    @property
    def latent_size(self) -> int:
        return self.tokens * self.token_dim + self.proprio_dim

    def to_dict(self) -> dict:
        return asdict(self)


ENCODERS = ("mae", "dinov2")
DINOV2_VITS14: dict[str, Any] = dict(
    image_size=196, patch=14, encoder_dim=384, encoder_depth=12, encoder_heads=6, token_dim=384, encoder="dinov2"
)  # DinoWMConfig(**DINOV2_VITS14, ...): DINO-WM's own encoder


def make_encoder(cfg: DinoWMConfig) -> PatchEncoder | DinoV2Encoder:
    """The frozen frame encoder the config names: (B, 3, H, W) in [-1, 1] -> (B, tokens, token_dim)."""
    if cfg.encoder == "dinov2":
        from .dinov2 import DinoV2Config, DinoV2Encoder

        return DinoV2Encoder(
            DinoV2Config(cfg.image_size, cfg.patch, cfg.encoder_dim, cfg.encoder_depth, cfg.encoder_heads)
        )
    return PatchEncoder(cfg)


class PatchEncoder(PatchViT):
    """ViT over 16x16 patches of a 64 px frame -> (N, token_dim) patch latents, layer-normalised."""

    def __init__(self, cfg: DinoWMConfig) -> None:
        super().__init__(cfg.image_size, cfg.patch, cfg.encoder_dim, cfg.encoder_depth, cfg.encoder_heads)
        self.cfg = cfg
        self.head = nn.Linear(cfg.encoder_dim, cfg.token_dim)
        self.out_norm = nn.LayerNorm(cfg.token_dim, elementwise_affine=False)

    def forward(self, images: torch.Tensor, keep: torch.Tensor | None = None) -> torch.Tensor:
        """(B, 3, H, W) in [-1, 1] -> (B, N, token_dim); ``keep`` (B, K) selects visible patches (MAE)."""
        x = self.tokens(images)
        if keep is not None:
            x = torch.gather(x, 1, keep[..., None].expand(-1, -1, x.shape[-1]))
        return self.out_norm(self.head(self.trunk(x)))


class Predictor(nn.Module):
    """Frame-causal ViT: tokens of frames 0..T-1 (+ their actions) -> tokens and proprio of frames 1..T."""

    mask: torch.Tensor  # a buffer (register_buffer)

    def __init__(self, cfg: DinoWMConfig) -> None:
        super().__init__()
        self.cfg = cfg
        dim = cfg.token_dim + cfg.action_emb + cfg.proprio_emb
        self.action_encoder = nn.Linear(cfg.action_dim, cfg.action_emb)  # DINO-WM's 1x1 Conv1d
        self.proprio_encoder = nn.Linear(cfg.proprio_dim, cfg.proprio_emb)
        self.pos = nn.Parameter(torch.randn(1, cfg.history * cfg.tokens, dim) * 0.02)
        self.blocks = nn.ModuleList(
            Block(dim, cfg.predictor_heads, cfg.predictor_mlp, cfg.dropout) for _ in range(cfg.predictor_depth)
        )
        self.norm = nn.LayerNorm(dim)
        self.token_head = nn.Linear(dim, cfg.token_dim)
        self.proprio_head = nn.Linear(dim, cfg.proprio_dim)
        self.register_buffer("mask", frame_causal_mask(cfg.history, cfg.tokens), persistent=False)

    def forward(
        self, tokens: torch.Tensor, proprio: torch.Tensor, actions: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """tokens (B, T, N, Dt), proprio (B, T, P), actions (B, T, A) -> next tokens and next proprio, same shapes."""
        b, t, n, _ = tokens.shape
        x = self.embed(tokens, proprio, actions, 0)
        mask = self.mask[: t * n, : t * n]
        for block in self.blocks:
            x = block(x, mask)
        x = self.norm(x).view(b, t, n, -1)
        return self.token_head(x), self.proprio_head(x.mean(2))

    def next_frame(
        self, tokens: torch.Tensor, proprio: torch.Tensor, actions: torch.Tensor, shared: int
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The last frame of ``forward`` ((B, N, Dt), (B, P)) computed as :func:`~models.vit.last_frame` does,
        the first ``shared`` frames being the same for every batch entry (entry 0 is read)."""
        n = tokens.shape[2]
        own = self.embed(tokens[:, shared:], proprio[:, shared:], actions[:, shared:], shared)
        common = self.embed(tokens[:1, :shared], proprio[:1, :shared], actions[:1, :shared], 0)
        x = self.norm(last_frame(self.blocks, common, own, n))
        return self.token_head(x), self.proprio_head(x.mean(1))

    def embed(self, tokens: torch.Tensor, proprio: torch.Tensor, actions: torch.Tensor, first: int) -> torch.Tensor:
        """Frames (B, T, N, Dt) with their proprio and actions -> (B, T x N, D) input tokens, the positions
        those of frames ``first`` .. ``first + T - 1``."""
        b, t, n, _ = tokens.shape
        extra = torch.cat([self.action_encoder(actions), self.proprio_encoder(proprio)], -1)
        x = torch.cat([tokens, extra[:, :, None].expand(-1, -1, n, -1)], -1).reshape(
            b, t * n, extra.shape[-1] + tokens.shape[-1]
        )
        return x + self.pos[:, first * n : (first + t) * n]


class MAEDecoder(nn.Module):
    """Light decoder for encoder pretraining: visible latents + mask tokens -> pixels of every patch."""

    def __init__(self, cfg: DinoWMConfig, dim: int = 64, depth: int = 2) -> None:
        super().__init__()
        self.cfg = cfg
        self.inp = nn.Linear(cfg.token_dim, dim)
        self.mask_token = nn.Parameter(torch.zeros(1, 1, dim))
        self.pos = nn.Parameter(torch.randn(1, cfg.tokens, dim) * 0.02)
        self.blocks = nn.ModuleList(Block(dim, 4) for _ in range(depth))
        self.out = nn.Linear(dim, 3 * cfg.patch * cfg.patch)

    def forward(self, latents: torch.Tensor, keep: torch.Tensor) -> torch.Tensor:
        b = latents.shape[0]
        x = self.mask_token.expand(b, self.cfg.tokens, -1).clone()
        visible = self.inp(latents)  # bf16 under autocast: the scatter needs one dtype
        x = x.to(visible.dtype).scatter_(1, keep[..., None].expand(-1, -1, x.shape[-1]), visible)
        x = x + self.pos
        for block in self.blocks:
            x = block(x)
        return self.out(x)


def mae_loss(
    encoder: PatchEncoder,
    decoder: MAEDecoder,
    images: torch.Tensor,
    mask_ratio: float,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """Masked-autoencoder loss: reconstruct the (per-patch normalised) pixels of hidden patches."""
    b, n = images.shape[0], encoder.cfg.tokens
    visible = max(1, round(n * (1 - mask_ratio)))
    order = torch.rand(b, n, generator=generator).argsort(1)
    keep, hidden = order[:, :visible], order[:, visible:]
    recon = decoder(encoder(images, keep), keep)
    target = patchify(images, encoder.cfg.patch)
    target = (target - target.mean(-1, keepdim=True)) / (target.var(-1, keepdim=True) + 1e-6).sqrt()
    pick = hidden[..., None].expand(-1, -1, target.shape[-1])
    return F.mse_loss(torch.gather(recon, 1, pick), torch.gather(target, 1, pick))
