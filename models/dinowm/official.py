"""Official DINO-WM run folders (``hydra.yaml`` + ``checkpoints/model_latest.pth``), read without running their code.

DINO-WM's ``train.py`` pickles whole modules (``predictor``, ``action_encoder``,
``proprio_encoder``, optionally ``decoder``) and its optimizers wrapped by
accelerate. A restricted unpickler reads it: tensors are rebuilt by torch's own
functions, every class under ``models.``, ``torch.nn.``, ``torch.optim.``,
``torch.amp.`` or ``accelerate.`` (and ``torch.device``) becomes an inert record
of its pickled state (nothing is imported, no constructor or method of theirs
runs), and any other global is refused by name. The records' parameters are
copied into this module's re-implementation of the official layout (same
attribute names): a ViT predictor whose attention has its own norm and a
bias-free qkv, and 1x1 Conv1d action and proprioception embeddings. The DINOv2
encoder is not in the checkpoint (DINO-WM loads it from torch hub): pass a local
hub state dict. Frames are preprocessed as DINO-WM's dataset and world model do
(:func:`~pytest_wmrobust.models.pixels.dinowm_images`); rollouts keep each
patch's own predicted proprioception, as ``VWorldModel.rollout`` does.
Normalisation statistics come from the dataset in DINO-WM; ``wmrobust-norms.json``
in the folder gives them here in DINO-WM's shape (identity otherwise, said in the
provenance).
"""

from __future__ import annotations

import hashlib
import pickle
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch
from torch import nn

from pytest_wmrobust.wm import CheckpointError, file_digest

from ..actions import NormalisedActions
from ..checkpoint import check_container
from ..pixels import check_frames, dinowm_images
from ..rollout import slide
from .dinov2 import DinoV2Config, DinoV2Encoder, load_dinov2
from .run_files import RunConfig, read_hydra, read_norms

STUB_PREFIXES = ("models.", "torch.nn.", "torch.optim.", "torch.amp.", "torch.cuda.amp.", "accelerate.")
STUB_NAMES = {("torch", "device")}  # accelerate's state records hold devices; a record is all they need to be
TORCH_GLOBALS = {
    ("torch._utils", n) for n in ("_rebuild_tensor_v2", "_rebuild_parameter", "_rebuild_parameter_with_state")
}
PLAIN_GLOBALS = {
    ("collections", "OrderedDict"),
    ("collections", "defaultdict"),
    ("builtins", "dict"),
    ("builtins", "set"),
    ("builtins", "object"),
    ("copyreg", "_reconstructor"),
}  # containers only: none runs foreign code


class Pickled:
    """An inert stand-in for a pickled object of a foreign class: keeps its state, runs nothing."""

    qualname = "?"

    def __new__(cls, *args: Any, **kwargs: Any) -> Pickled:
        return object.__new__(cls)

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args = args  # a record called with arguments (an enum member, a torch.device) keeps them

    def __setstate__(self, state: Any) -> None:
        self.state = state


_STUBS: dict[str, type] = {}


def _stub(qualname: str) -> type:
    if qualname not in _STUBS:
        _STUBS[qualname] = type(qualname.rsplit(".", 1)[-1], (Pickled,), {"qualname": qualname})
    return _STUBS[qualname]


class _Unpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str) -> Any:
        module = {"__builtin__": "builtins", "copy_reg": "copyreg"}.get(module, module)  # protocol-2 spellings
        if (module, name) in TORCH_GLOBALS | PLAIN_GLOBALS:
            return super().find_class(module, name)
        if module == "torch" and (name.endswith("Storage") or name in ("float32", "float16", "bfloat16", "int64")):
            return getattr(torch, name)
        if module.startswith(STUB_PREFIXES) or (module, name) in STUB_NAMES:
            return _stub(f"{module}.{name}")
        raise pickle.UnpicklingError(f"global {module}.{name} is not allowed in a DINO-WM checkpoint")


class RestrictedPickle:
    """A ``pickle_module`` for ``torch.load``: only tensors, plain containers and inert stand-ins."""

    Unpickler = _Unpickler
    load = pickle.load
    __name__ = "pytest_wmrobust.models.dinowm.official.RestrictedPickle"


def state_dict_of(obj: Pickled, prefix: str = "") -> dict[str, torch.Tensor]:
    """The parameters and persistent buffers of a pickled module record, with their dotted names."""
    st = obj.state if isinstance(getattr(obj, "state", None), dict) else {}
    out: dict[str, torch.Tensor] = {}
    skip = st.get("_non_persistent_buffers_set", set())
    for group in ("_parameters", "_buffers"):
        for name, tensor in (st.get(group) or {}).items():
            if tensor is not None and name not in skip:
                out[prefix + name] = tensor.detach() if isinstance(tensor, torch.Tensor) else tensor
    for name, child in (st.get("_modules") or {}).items():
        if child is not None:
            out.update(state_dict_of(child, f"{prefix}{name}."))
    return out


class _Attention(nn.Module):
    def __init__(self, dim: int, heads: int, dim_head: int) -> None:
        super().__init__()
        self.heads = heads
        self.norm = nn.LayerNorm(dim)
        self.to_qkv = nn.Linear(dim, 3 * heads * dim_head, bias=False)
        self.to_out = nn.Sequential(nn.Linear(heads * dim_head, dim), nn.Dropout(0.0))

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        b, n, _ = x.shape
        q, k, v = self.to_qkv(self.norm(x)).view(b, n, 3, self.heads, -1).permute(2, 0, 3, 1, 4)
        out = torch.nn.functional.scaled_dot_product_attention(q, k, v, attn_mask=mask)
        return self.to_out(out.transpose(1, 2).reshape(b, n, -1))


class _FeedForward(nn.Module):
    def __init__(self, dim: int, hidden: int) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.LayerNorm(dim),
            nn.Linear(dim, hidden),
            nn.GELU(),
            nn.Dropout(0.0),
            nn.Linear(hidden, dim),
            nn.Dropout(0.0),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class _Transformer(nn.Module):
    def __init__(self, dim: int, depth: int, heads: int, dim_head: int, mlp: int) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(dim)
        self.layers = nn.ModuleList(
            nn.ModuleList([_Attention(dim, heads, dim_head), _FeedForward(dim, mlp)]) for _ in range(depth)
        )

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        for layer in self.layers:
            attn, ff = cast(nn.ModuleList, layer)  # (attention, feed-forward), in the official key layout
            x = attn(x, mask) + x
            x = ff(x) + x
        return self.norm(x)


class ViTPredictor(nn.Module):
    """The official predictor's layout: learned positions over frames x patches, a frame-causal transformer."""

    def __init__(self, patches: int, frames: int, dim: int, depth: int, heads: int, dim_head: int, mlp: int) -> None:
        super().__init__()
        self.patches = patches
        self.pos_embedding = nn.Parameter(torch.zeros(1, frames * patches, dim))
        self.transformer = _Transformer(dim, depth, heads, dim_head, mlp)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        n = x.shape[1]
        frame = torch.arange(n, device=x.device) // self.patches
        return self.transformer(x + self.pos_embedding[:, :n], frame[:, None] >= frame[None, :])


class ProprioceptiveEmbedding(nn.Module):
    """The official 1x1 Conv1d embedding of proprioception or frameskip action blocks."""

    def __init__(self, in_chans: int, emb_dim: int) -> None:
        super().__init__()
        self.patch_embed = nn.Conv1d(in_chans, emb_dim, kernel_size=1, stride=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.patch_embed(x.transpose(1, 2)).transpose(1, 2)


@dataclass(frozen=True)
class OfficialShapes:
    """Shapes read off the checkpoint's tensors, the DINOv2 file and ``hydra.yaml``."""

    patches: int
    frames: int
    dim: int
    depth: int
    heads: int
    dim_head: int
    mlp: int
    action_in: int
    action_emb: int
    proprio_in: int
    proprio_emb: int
    frameskip: int
    visual_dim: int
    img_size: int  # DINO-WM's dataset transform size (hydra img_size)
    encoder_size: int  # its encoder_transform size: (img_size // 16) x patch


class OfficialDinoWM(NormalisedActions, nn.Module):
    """An official DINO-WM checkpoint as a :class:`pytest_wmrobust.wm.WorldModel`.

    Latent per frame: for each patch, its DINOv2 token and its own proprioception embedding (patches x (D + E)),
    as ``VWorldModel`` carries them; encoding tiles the one embedding over the patches, prediction gives each its own.
    """

    name = "dinowm"
    NORMS = ("action_mean", "action_std", "proprio_mean", "proprio_std")
    action_mean: torch.Tensor  # buffers (register_buffer), declared for the type checker
    action_std: torch.Tensor
    proprio_mean: torch.Tensor
    proprio_std: torch.Tensor
    provenance: dict  # set by the loader: where the weights came from

    def __init__(
        self, shapes: OfficialShapes, encoder: nn.Module, norms: dict[str, np.ndarray], alpha: float = 1.0
    ) -> None:
        super().__init__()
        s = self.shapes = shapes
        self.encoder = encoder
        self.predictor = ViTPredictor(s.patches, s.frames, s.dim, s.depth, s.heads, s.dim_head, s.mlp)
        self.action_encoder = ProprioceptiveEmbedding(s.action_in, s.action_emb)
        self.proprio_encoder = ProprioceptiveEmbedding(s.proprio_in, s.proprio_emb)
        self.history, self.frameskip, self.alpha = s.frames, s.frameskip, alpha
        self.env_action_dim = s.action_in // s.frameskip
        self.digest = "untrained"
        for key, size in (
            ("action_mean", s.action_in),
            ("action_std", s.action_in),
            ("proprio_mean", s.proprio_in),
            ("proprio_std", s.proprio_in),
        ):
            default = np.ones(size) if key.endswith("std") else np.zeros(size)
            self.register_buffer(key, torch.as_tensor(norms.get(key, default), dtype=torch.float32))

    @torch.no_grad()
    def encode(self, frames: np.ndarray, proprio: np.ndarray | None) -> torch.Tensor:
        frames = check_frames(self.name, frames)
        s, device = self.shapes, self.action_mean.device
        b, t = frames.shape[:2]
        if proprio is None:
            raise ValueError("an official dinowm checkpoint needs proprioception with every frame")
        p = np.asarray(proprio, np.float32)
        if p.shape != (b, t, s.proprio_in):
            raise ValueError(
                f"dinowm.encode: proprio of shape {p.shape}, expected ({b}, {t}, {s.proprio_in}) for "
                f"frames of shape {frames.shape}"
            )
        visual = self.encoder(dinowm_images(frames, s.img_size, s.encoder_size, device)).reshape(b, t, s.patches, -1)
        emb = self.proprio_encoder((torch.from_numpy(p).to(device) - self.proprio_mean) / self.proprio_std)
        return torch.cat([visual, emb[:, :, None].expand(-1, -1, s.patches, -1)], -1).reshape(b, t, -1)

    @torch.no_grad()
    def rollout(self, context: torch.Tensor, past_actions: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return slide(self._next, context, past_actions, actions)

    def _next(self, window: torch.Tensor, actions: torch.Tensor, shared: int) -> torch.Tensor:
        """The upstream predictor over the whole window (``shared`` is not used: its numbers are upstream's)."""
        b, t, _ = window.shape
        p = self.shapes.patches
        z = window.reshape(b, t, p, -1)
        act = self.action_encoder(actions)[:, :, None].expand(-1, -1, p, -1)
        out = self.predictor(torch.cat([z, act], -1).reshape(b, t * p, -1)).reshape(b, t, p, -1)
        # the last frame's prediction, action part dropped: each patch keeps its own visual and proprio prediction
        return out[:, -1, :, : z.shape[-1]].flatten(1)

    @property
    def distance_doc(self) -> str:
        """What ``distance`` is, for reports: the planner's cost, which every stage measures in."""
        return (
            f"MSE over patch latents + alpha x MSE of patch 0's proprioception embedding, alpha = {self.alpha:g} "
            "(DINO-WM's objective_fn_last; the planner's cost)"
        )

    def distance(self, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        p, d = self.shapes.patches, self.shapes.visual_dim
        sq = (a.reshape(*a.shape[:-1], p, -1) - b.reshape(*b.shape[:-1], p, -1)).pow(2)
        return sq[..., :d].mean((-1, -2)) + self.alpha * sq[..., 0, d:].mean(-1)


def _shapes(
    ckpt: Path, cfg: RunConfig | None, states: dict[str, dict[str, torch.Tensor]], encoder: DinoV2Encoder
) -> tuple[OfficialShapes | None, list[str]]:
    """The layout the weights and ``hydra.yaml`` describe together, and each way they disagree."""
    pred, act, prop = states["predictor"], states["action_encoder"], states["proprio_encoder"]
    need = ("pos_embedding", "transformer.layers.0.0.to_qkv.weight", "transformer.layers.0.1.net.1.weight")
    lacking = [k for k in need if k not in pred] + [
        f"{part}.patch_embed.weight"
        for part, st in (("action_encoder", act), ("proprio_encoder", prop))
        if "patch_embed.weight" not in st
    ]
    if lacking:
        return None, [f"{ckpt.name} lacks {', '.join(lacking)}, which the official modules have"]
    if cfg is None:
        return None, []
    pos, qkv = pred["pos_embedding"], pred["transformer.layers.0.0.to_qkv.weight"]
    depth = len({k.split(".")[2] for k in pred if k.startswith("transformer.layers.")})
    (act_emb, act_in), (prop_emb, prop_in) = act["patch_embed.weight"].shape[:2], prop["patch_embed.weight"].shape[:2]
    side, visual = cfg.img_size // 16, encoder.cfg.dim
    problems = []
    if pos.shape[1] != cfg.num_hist * side * side:
        problems.append(
            f"predictor.pos_embedding covers {pos.shape[1]} tokens, but num_hist {cfg.num_hist} x "
            f"(img_size {cfg.img_size} // 16)^2 patches = {cfg.num_hist * side * side}"
        )
    if pos.shape[2] != visual + act_emb + prop_emb:
        problems.append(
            f"predictor width {pos.shape[2]} != DINOv2 width {visual} + action embedding {act_emb} + "
            f"proprio embedding {prop_emb} (is it the run's DINOv2?)"
        )
    if qkv.shape[0] % (3 * cfg.heads) or (cfg.dim_head or 64) != qkv.shape[0] // (3 * cfg.heads):
        problems.append(
            f"to_qkv has {qkv.shape[0]} rows, not 3 x predictor.heads {cfg.heads} x dim_head "
            f"{cfg.dim_head or 64}{'' if cfg.dim_head else ' (the ViTPredictor default)'}"
        )
    for field, found, wanted in (
        ("predictor.depth", depth, cfg.depth),
        ("action_emb_dim", act_emb, cfg.action_emb),
        ("proprio_emb_dim", prop_emb, cfg.proprio_emb),
    ):
        if wanted is not None and found != wanted:
            problems.append(f"hydra.yaml {field} {wanted}, the weights have {found}")
    if act_in % cfg.frameskip:
        problems.append(f"action embedding input {act_in} is not a multiple of frameskip {cfg.frameskip}")
    if problems:
        return None, problems
    return OfficialShapes(
        patches=side * side,
        frames=cfg.num_hist,
        dim=pos.shape[2],
        depth=depth,
        heads=cfg.heads,
        dim_head=qkv.shape[0] // 3 // cfg.heads,
        mlp=pred["transformer.layers.0.1.net.1.weight"].shape[0],
        action_in=act_in,
        action_emb=act_emb,
        proprio_in=prop_in,
        proprio_emb=prop_emb,
        frameskip=cfg.frameskip,
        visual_dim=visual,
        img_size=cfg.img_size,
        encoder_size=side * encoder.cfg.patch,
    ), []


def load_run_folder(
    folder: Path, dinov2: Path, device: str = "cpu", dinov2_cfg: DinoV2Config | None = None
) -> OfficialDinoWM:
    """An official DINO-WM run folder with a local DINOv2 hub state dict for its encoder (shapes read off the file
    unless ``dinov2_cfg`` gives them); ``CheckpointError`` listing everything that does not fit."""
    hydra, ckpt = folder / "hydra.yaml", folder / "checkpoints" / "model_latest.pth"
    for p in (hydra, ckpt):
        if not p.is_file():
            raise CheckpointError(
                f"{folder}: an official DINO-WM run folder needs {p.relative_to(folder)}, which is missing"
            )
    cfg, problems = read_hydra(hydra)
    check_container(ckpt, "DINO-WM's train.py (torch.save)")
    try:
        blob = torch.load(ckpt, map_location=device, pickle_module=RestrictedPickle, weights_only=False)
    except pickle.UnpicklingError as err:
        raise CheckpointError(f"{ckpt}: refused: {err}") from None
    except Exception as err:  # a damaged zip or pickle raises many types
        raise CheckpointError(f"{ckpt}: not a readable DINO-WM checkpoint ({type(err).__name__}: {err})") from None
    parts = ("predictor", "action_encoder", "proprio_encoder")
    missing = [k for k in parts if not isinstance(blob, dict) or not isinstance(blob.get(k), Pickled)]
    if missing:
        found = sorted(blob) if isinstance(blob, dict) else type(blob).__name__
        raise CheckpointError(f"{ckpt}: no pickled {', '.join(missing)} module(s); found: {found}")
    states = {k: state_dict_of(blob[k]) for k in parts}
    encoder = load_dinov2(dinov2, dinov2_cfg, device)
    shapes, more = _shapes(ckpt, cfg, states, encoder)
    if problems + more or shapes is None:  # (no shapes: problems say why)
        raise CheckpointError(
            f"{folder}: does not fit an official DINO-WM run (ViT predictor, concat_dim 1, DINOv2 "
            f"patch tokens): {'; '.join(problems + more)}"
        )
    norms_file = folder / "wmrobust-norms.json"
    norms = (
        read_norms(norms_file, shapes.frameskip, shapes.action_in, shapes.proprio_in) if norms_file.is_file() else {}
    )
    model = OfficialDinoWM(shapes, encoder, norms).to(device)
    from ..checkpoint import check_state_dict

    for part in parts:
        check_state_dict(ckpt, getattr(model, part), states[part])
        getattr(model, part).load_state_dict(states[part])
    files = [ckpt, dinov2] + ([norms_file] if norms else [])
    model.provenance = {
        "source": str(folder),
        "format": "official DINO-WM run folder",
        "epoch": blob.get("epoch"),
        "dinov2": str(dinov2),
        "normalisation": "wmrobust-norms.json" if norms else "identity (no wmrobust-norms.json)",
        "preprocessing": f"DINO-WM's: /255, Resize({shapes.img_size}) + CenterCrop, Normalize(0.5, 0.5), "
        f"Resize({shapes.encoder_size}), bilinear with antialias",
        "ignored": sorted(str(k) for k in blob if k not in (*parts, "epoch")),
    }
    model.digest = hashlib.sha256(" ".join(file_digest(f) for f in files).encode()).hexdigest()
    return model.eval()
