"""stable-worldmodel's LeWM, re-implemented from its definition (``stable_worldmodel/wm/lewm``), for planning.

The layout, names and arithmetic follow upstream so that its ``state_dict`` loads as is:

* ``encoder``: a Hugging Face ``ViTModel`` (built by stable-pretraining's ``vit_hf``, no pooler): conv patch
  embedding, CLS token, learned positions, pre-norm layers (``layernorm_before``/``layernorm_after``, biased
  q/k/v, exact GELU), final ``layernorm``; names as transformers 5.x writes them (4.x names are renamed on load).
  The frame's embedding is the CLS output through ``projector``.
* ``projector`` / ``pred_proj``: ``MLP`` = Linear, BatchNorm1d (or LayerNorm, or none), GELU, Linear.
* ``action_encoder``: ``Embedder`` = a kernel-1 Conv1d over time, then Linear, SiLU, Linear.
* ``predictor``: learned frame positions, optional input/condition/output projections, AdaLN-zero blocks whose
  attention (own LayerNorm, bias-free ``to_qkv``, causal over frames) and feed-forward (own LayerNorm) sit
  inside the modulation; final LayerNorm. ``pred_proj`` maps its output back to the embedding space.

Frames are preprocessed as upstream's planning (``scripts/plan/eval_wm.py``): scale to [0, 1], ImageNet
mean/std, then bilinear resize with antialias to the encoder's image size. The planner cost is upstream's
``GoalMSE``: squared error summed over the embedding.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from ..actions import NormalisedActions
from ..pixels import check_frames
from ..rollout import slide

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
ENV_ACTION_DIM = 5  # OGBench manipspace (dx, dy, dz, dyaw, gripper): the action of every env this plugin runs


@dataclass(frozen=True)
class MLPShape:
    """An upstream ``MLP``: in -> hidden (norm, GELU) -> out; ``norm`` is "batch", "layer" or "none"."""

    input_dim: int
    hidden_dim: int
    output_dim: int
    norm: str = "batch"
    norm_eps: float = 1e-5


@dataclass(frozen=True)
class UpstreamShapes:
    """Every shape of a stable-worldmodel LeWM, as its ``config.json`` gives them (see ``upstream_folder``)."""

    image_size: int
    patch_size: int
    vit_dim: int
    vit_depth: int
    vit_heads: int
    vit_mlp: int
    vit_eps: float
    qkv_bias: bool
    mask_token: bool
    frames: int
    depth: int
    heads: int
    dim_head: int
    mlp_dim: int
    input_dim: int
    hidden_dim: int
    output_dim: int
    action_input: int
    action_smoothed: int
    action_emb: int
    action_mlp_scale: int
    projector: MLPShape | None
    pred_proj: MLPShape | None

    @property
    def embed_dim(self) -> int:
        """Size of a frame's embedding (the latent the planner compares)."""
        return self.projector.output_dim if self.projector else self.vit_dim

    def to_dict(self) -> dict:
        return asdict(self)


# -- encoder: transformers' ViTModel ----------------------------------------------------------------------
class _PatchEmbeddings(nn.Module):
    def __init__(self, s: UpstreamShapes) -> None:
        super().__init__()
        self.projection = nn.Conv2d(3, s.vit_dim, kernel_size=s.patch_size, stride=s.patch_size)


class _Embeddings(nn.Module):
    def __init__(self, s: UpstreamShapes) -> None:
        super().__init__()
        self.cls_token = nn.Parameter(torch.zeros(1, 1, s.vit_dim))
        self.mask_token = nn.Parameter(torch.zeros(1, 1, s.vit_dim)) if s.mask_token else None  # unused at inference
        self.patch_embeddings = _PatchEmbeddings(s)
        self.position_embeddings = nn.Parameter(torch.zeros(1, (s.image_size // s.patch_size) ** 2 + 1, s.vit_dim))

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        x = self.patch_embeddings.projection(images).flatten(2).transpose(1, 2)
        x = torch.cat([self.cls_token.expand(x.shape[0], -1, -1), x], 1)
        return x + self.position_embeddings


class _ViTAttention(nn.Module):
    def __init__(self, s: UpstreamShapes) -> None:
        super().__init__()
        self.heads = s.vit_heads
        self.q_proj = nn.Linear(s.vit_dim, s.vit_dim, bias=s.qkv_bias)
        self.k_proj = nn.Linear(s.vit_dim, s.vit_dim, bias=s.qkv_bias)
        self.v_proj = nn.Linear(s.vit_dim, s.vit_dim, bias=s.qkv_bias)
        self.o_proj = nn.Linear(s.vit_dim, s.vit_dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, n, d = x.shape
        q, k, v = (
            p(x).view(b, n, self.heads, d // self.heads).transpose(1, 2)
            for p in (self.q_proj, self.k_proj, self.v_proj)
        )
        return self.o_proj(F.scaled_dot_product_attention(q, k, v).transpose(1, 2).reshape(b, n, d))


class _ViTMLP(nn.Module):
    def __init__(self, s: UpstreamShapes) -> None:
        super().__init__()
        self.fc1 = nn.Linear(s.vit_dim, s.vit_mlp)
        self.fc2 = nn.Linear(s.vit_mlp, s.vit_dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc2(F.gelu(self.fc1(x)))


class _ViTLayer(nn.Module):
    def __init__(self, s: UpstreamShapes) -> None:
        super().__init__()
        self.attention = _ViTAttention(s)
        self.layernorm_before = nn.LayerNorm(s.vit_dim, eps=s.vit_eps)
        self.layernorm_after = nn.LayerNorm(s.vit_dim, eps=s.vit_eps)
        self.mlp = _ViTMLP(s)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.attention(self.layernorm_before(x))
        return x + self.mlp(self.layernorm_after(x))


class ViTEncoder(nn.Module):
    """transformers' ``ViTModel`` without pooler: (N, 3, S, S) normalised images -> (N, 1 + patches, dim)."""

    def __init__(self, s: UpstreamShapes) -> None:
        super().__init__()
        self.embeddings = _Embeddings(s)
        self.layers = nn.ModuleList(_ViTLayer(s) for _ in range(s.vit_depth))
        self.layernorm = nn.LayerNorm(s.vit_dim, eps=s.vit_eps)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        x = self.embeddings(images)
        for layer in self.layers:
            x = layer(x)
        return self.layernorm(x)


# -- predictor, action embedder, MLPs: stable_worldmodel/wm/lewm/module.py -------------------------------------
class _Attention(nn.Module):
    def __init__(self, dim: int, heads: int, dim_head: int) -> None:
        super().__init__()
        inner = heads * dim_head
        self.heads = heads
        self.norm = nn.LayerNorm(dim)
        self.to_qkv = nn.Linear(dim, 3 * inner, bias=False)
        self.to_out = nn.Identity() if heads == 1 and dim_head == dim else nn.Sequential(nn.Linear(inner, dim))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, t, _ = x.shape
        q, k, v = (c.view(b, t, self.heads, -1).transpose(1, 2) for c in self.to_qkv(self.norm(x)).chunk(3, -1))
        out = F.scaled_dot_product_attention(q, k, v, is_causal=True)
        return self.to_out(out.transpose(1, 2).reshape(b, t, -1))


class _FeedForward(nn.Module):
    def __init__(self, dim: int, hidden: int) -> None:
        super().__init__()
        # index 3 is upstream's dropout (identity at inference), so the second Linear keeps its key ``net.4``
        self.net = nn.Sequential(
            nn.LayerNorm(dim), nn.Linear(dim, hidden), nn.GELU(), nn.Identity(), nn.Linear(hidden, dim)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class _ConditionalBlock(nn.Module):
    """AdaLN-zero: shift, scale and gate of both sub-layers come from the action condition."""

    def __init__(self, dim: int, heads: int, dim_head: int, mlp_dim: int) -> None:
        super().__init__()
        self.attn = _Attention(dim, heads, dim_head)
        self.mlp = _FeedForward(dim, mlp_dim)
        self.norm1 = nn.LayerNorm(dim, elementwise_affine=False, eps=1e-6)
        self.norm2 = nn.LayerNorm(dim, elementwise_affine=False, eps=1e-6)
        self.adaLN_modulation = nn.Sequential(nn.SiLU(), nn.Linear(dim, 6 * dim))

    def forward(self, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        shift1, scale1, gate1, shift2, scale2, gate2 = self.adaLN_modulation(c).chunk(6, -1)
        x = x + gate1 * self.attn(self.norm1(x) * (1 + scale1) + shift1)
        return x + gate2 * self.mlp(self.norm2(x) * (1 + scale2) + shift2)


def _linear_or_identity(a: int, b: int) -> nn.Module:
    return nn.Linear(a, b) if a != b else nn.Identity()


class _Transformer(nn.Module):
    def __init__(self, s: UpstreamShapes) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(s.hidden_dim)
        self.layers = nn.ModuleList(
            _ConditionalBlock(s.hidden_dim, s.heads, s.dim_head, s.mlp_dim) for _ in range(s.depth)
        )
        self.input_proj = _linear_or_identity(s.input_dim, s.hidden_dim)
        self.cond_proj = _linear_or_identity(s.input_dim, s.hidden_dim)
        self.output_proj = _linear_or_identity(s.hidden_dim, s.output_dim)

    def forward(self, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        x, c = self.input_proj(x), self.cond_proj(c)
        for block in self.layers:
            x = block(x, c)
        return self.output_proj(self.norm(x))


class Predictor(nn.Module):
    """Embeddings (B, T, input_dim) + action embeddings (B, T, input_dim) -> (B, T, output_dim), causal over T."""

    def __init__(self, s: UpstreamShapes) -> None:
        super().__init__()
        self.pos_embedding = nn.Parameter(torch.zeros(1, s.frames, s.input_dim))
        self.transformer = _Transformer(s)

    def forward(self, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        return self.transformer(x + self.pos_embedding[:, : x.shape[1]], c)


class Embedder(nn.Module):
    """Action blocks (B, T, A) -> (B, T, emb): kernel-1 Conv1d over time, then an MLP."""

    def __init__(self, s: UpstreamShapes) -> None:
        super().__init__()
        self.patch_embed = nn.Conv1d(s.action_input, s.action_smoothed, kernel_size=1)
        hidden = s.action_mlp_scale * s.action_emb
        self.embed = nn.Sequential(nn.Linear(s.action_smoothed, hidden), nn.SiLU(), nn.Linear(hidden, s.action_emb))

    def forward(self, actions: torch.Tensor) -> torch.Tensor:
        return self.embed(self.patch_embed(actions.float().transpose(1, 2)).transpose(1, 2))


class MLP(nn.Module):
    """Linear, norm, GELU, Linear over (N, D) rows."""

    def __init__(self, m: MLPShape) -> None:
        super().__init__()
        norm = {
            "batch": lambda: nn.BatchNorm1d(m.hidden_dim, eps=m.norm_eps),
            "layer": lambda: nn.LayerNorm(m.hidden_dim, eps=m.norm_eps),
            "none": nn.Identity,
        }[m.norm]()
        self.net = nn.Sequential(
            nn.Linear(m.input_dim, m.hidden_dim), norm, nn.GELU(), nn.Linear(m.hidden_dim, m.output_dim)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


def imagenet_images(frames: np.ndarray, size: int, device: torch.device | str = "cpu") -> torch.Tensor:
    """uint8 (..., h, w, 3) square frames -> (prod(...), 3, size, size): [0, 1], ImageNet mean/std, then resized.

    As upstream's planning transform (torchvision ToImage, ToDtype(scale), Normalize, Resize): normalise first,
    then bilinear interpolation with antialias; frames already at ``size`` are not resampled.
    """
    if frames.shape[-3] != frames.shape[-2]:
        raise ValueError(
            f"lewm.encode: stable-worldmodel LeWM takes square frames, got {frames.shape[-3]}x{frames.shape[-2]}"
        )
    x = torch.from_numpy(np.ascontiguousarray(frames.reshape(-1, *frames.shape[-3:]))).to(device)
    x = x.permute(0, 3, 1, 2).float().div_(255.0)
    mean = torch.tensor(IMAGENET_MEAN, device=x.device).view(1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD, device=x.device).view(1, 3, 1, 1)
    x = (x - mean) / std
    if x.shape[-1] != size:
        x = F.interpolate(x, size=(size, size), mode="bilinear", align_corners=False, antialias=True)
    return x


class StableWorldModelLeWM(nn.Module):
    """The modules of upstream ``LeWM`` under its attribute names, so its ``state_dict`` keys match."""

    def __init__(self, s: UpstreamShapes) -> None:
        super().__init__()
        self.cfg = s
        self.encoder = ViTEncoder(s)
        self.predictor = Predictor(s)
        self.action_encoder = Embedder(s)
        self.projector = MLP(s.projector) if s.projector else nn.Identity()
        self.pred_proj = MLP(s.pred_proj) if s.pred_proj else nn.Identity()


class UpstreamLeWM(NormalisedActions, nn.Module):
    """A stable-worldmodel LeWM implementing :class:`pytest_wmrobust.wm.WorldModel` (pixels only)."""

    name = "lewm"
    NORMS = ("action_mean", "action_std")
    action_mean: torch.Tensor  # buffers (register_buffer), declared for the type checker
    action_std: torch.Tensor
    provenance: dict  # set by the loader: where the weights came from

    def __init__(self, shapes: UpstreamShapes, norms: dict[str, np.ndarray] | None = None) -> None:
        super().__init__()
        self.cfg = shapes
        self.nets = StableWorldModelLeWM(shapes)
        self.history = shapes.frames
        self.env_action_dim = ENV_ACTION_DIM
        self.frameskip = shapes.action_input // ENV_ACTION_DIM
        self.digest = "untrained"
        self.trained_env = None  # a stable-worldmodel folder does not say which env its data came from
        norms = norms or {}
        a = shapes.action_input
        self.register_buffer("action_mean", torch.as_tensor(norms.get("action_mean", np.zeros(a)), dtype=torch.float32))
        self.register_buffer("action_std", torch.as_tensor(norms.get("action_std", np.ones(a)), dtype=torch.float32))

    @torch.no_grad()
    def encode(self, frames: np.ndarray, proprio: np.ndarray | None = None) -> torch.Tensor:
        """Frames (B, T, h, w, 3) uint8 -> embeddings (B, T, D); ``proprio`` is accepted, unused (LeWM sees pixels)."""
        frames = check_frames(self.name, frames)
        b, t = frames.shape[:2]
        images = imagenet_images(frames, self.cfg.image_size, self.action_mean.device)
        return self.nets.projector(self.nets.encoder(images)[:, 0]).reshape(b, t, -1)

    @torch.no_grad()
    def rollout(self, context: torch.Tensor, past_actions: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Upstream ``LeWM.rollout``: each prediction joins the last ``history`` embeddings, actions paired as there."""
        return slide(self._next, context, past_actions, actions)

    def predict(self, embeddings: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Upstream ``LeWM.predict`` on action blocks: (B, T, D), (B, T, A) -> (B, T, D); entry t predicts frame t+1."""
        out = self.nets.predictor(embeddings, self.nets.action_encoder(actions))
        return self.nets.pred_proj(out.flatten(0, 1)).view(*out.shape[:2], -1)

    def _next(self, window: torch.Tensor, actions: torch.Tensor, shared: int) -> torch.Tensor:
        """The upstream predictor over the whole window (``shared`` is not used: its numbers are upstream's)."""
        return self.predict(window, actions)[:, -1]

    @property
    def distance_doc(self) -> str:
        """What ``distance`` is, for reports: the planner's cost, which every stage measures in."""
        return "squared error summed over the projected CLS embedding (stable-worldmodel's GoalMSE, the planner's cost)"

    def distance(self, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        """GoalMSE with its default ``reduction='sum'``: (..., D) x (..., D) -> (...)."""
        return (a - b).pow(2).sum(-1)
