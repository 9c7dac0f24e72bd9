"""Official DINO-WM run folders (``hydra.yaml`` + ``checkpoints/model_latest.pth``), read without running their code.

The official checkpoint pickles whole modules (``predictor``, ``action_encoder``,
``proprio_encoder``, ``decoder``, optimizers). A restricted unpickler reads it:
tensors are rebuilt by torch's own functions, every class under ``models.``,
``torch.nn.`` or ``torch.optim.`` becomes an inert record of its pickled
state (no constructor, no method of theirs runs), and any other global is
refused by name. The records' parameters are copied into this module's
re-implementation of the official layout (same attribute names): a ViT
predictor whose attention has its own norm and a bias-free qkv of
``heads x 64``, and 1x1 Conv1d action and proprioception embeddings. The
DINOv2 encoder is not in the checkpoint (DINO-WM loads it from torch hub):
pass a local ViT-S/14 state dict. Normalisation statistics come from the
dataset in DINO-WM; an optional ``wmrobust-norms.json`` in the folder gives
them here (identity otherwise, said in the provenance).
"""

from __future__ import annotations

import json
import pickle
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from pytest_wmrobust.wm import CheckpointError, file_digest

from ..actions import NormalisedActions
from ..pixels import check_frames, to_images
from ..rollout import slide
from .dinov2 import DinoV2Config, load_dinov2

STUB_PREFIXES = ("models.", "torch.nn.", "torch.optim.")
TORCH_GLOBALS = {("torch._utils", n) for n in ("_rebuild_tensor_v2", "_rebuild_parameter", "_rebuild_parameter_with_state")}
PLAIN_GLOBALS = {("collections", "OrderedDict"), ("collections", "defaultdict"), ("builtins", "dict"), ("builtins", "set"),
                 ("builtins", "object"), ("copyreg", "_reconstructor")}  # containers only: none runs foreign code


class Pickled:
    """An inert stand-in for a pickled object of a foreign class: keeps its state, runs nothing."""

    qualname = "?"

    def __new__(cls, *args: Any, **kwargs: Any) -> Pickled:
        return object.__new__(cls)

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
        if module.startswith(STUB_PREFIXES):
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
    def __init__(self, dim: int, heads: int, dim_head: int):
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
    def __init__(self, dim: int, hidden: int):
        super().__init__()
        self.net = nn.Sequential(nn.LayerNorm(dim), nn.Linear(dim, hidden), nn.GELU(), nn.Dropout(0.0),
                                 nn.Linear(hidden, dim), nn.Dropout(0.0))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class _Transformer(nn.Module):
    def __init__(self, dim: int, depth: int, heads: int, dim_head: int, mlp: int):
        super().__init__()
        self.norm = nn.LayerNorm(dim)
        self.layers = nn.ModuleList(nn.ModuleList([_Attention(dim, heads, dim_head), _FeedForward(dim, mlp)])
                                    for _ in range(depth))

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        for attn, ff in self.layers:
            x = attn(x, mask) + x
            x = ff(x) + x
        return self.norm(x)


class ViTPredictor(nn.Module):
    """The official predictor's layout: learned positions over frames x patches, a frame-causal transformer."""

    def __init__(self, patches: int, frames: int, dim: int, depth: int, heads: int, dim_head: int, mlp: int):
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

    def __init__(self, in_chans: int, emb_dim: int):
        super().__init__()
        self.patch_embed = nn.Conv1d(in_chans, emb_dim, kernel_size=1, stride=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.patch_embed(x.transpose(1, 2)).transpose(1, 2)


@dataclass(frozen=True)
class OfficialShapes:
    """Shapes read off the checkpoint's tensors and ``hydra.yaml``."""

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


class OfficialDinoWM(NormalisedActions, nn.Module):
    """An official DINO-WM checkpoint as a :class:`pytest_wmrobust.wm.WorldModel` (latent: patch tokens + proprio emb)."""

    name = "dinowm"
    NORMS = ("action_mean", "action_std", "proprio_mean", "proprio_std")

    def __init__(self, shapes: OfficialShapes, encoder: nn.Module, norms: dict[str, np.ndarray], alpha: float = 1.0):
        super().__init__()
        s = self.shapes = shapes
        self.encoder = encoder
        self.predictor = ViTPredictor(s.patches, s.frames, s.dim, s.depth, s.heads, s.dim_head, s.mlp)
        self.action_encoder = ProprioceptiveEmbedding(s.action_in, s.action_emb)
        self.proprio_encoder = ProprioceptiveEmbedding(s.proprio_in, s.proprio_emb)
        self.history, self.frameskip, self.alpha = s.frames, s.frameskip, alpha
        self.env_action_dim = s.action_in // s.frameskip
        self.digest = "untrained"
        for key, size in (("action_mean", s.action_in), ("action_std", s.action_in), ("proprio_mean", s.proprio_in),
                          ("proprio_std", s.proprio_in)):
            default = np.ones(size) if key.endswith("std") else np.zeros(size)
            self.register_buffer(key, torch.as_tensor(norms.get(key, default), dtype=torch.float32))

    @torch.no_grad()
    def encode(self, frames: np.ndarray, proprio: np.ndarray | None) -> torch.Tensor:
        frames = check_frames(self.name, frames)
        if proprio is None:
            raise ValueError("an official dinowm checkpoint needs proprioception with every frame")
        b, t = frames.shape[:2]
        side = int(round(self.shapes.patches ** 0.5)) * self.encoder.cfg.patch
        visual = self.encoder(to_images(frames, side, self.action_mean.device)).reshape(b, t, -1)
        p = torch.as_tensor(np.asarray(proprio, np.float32), device=self.action_mean.device).reshape(b, t, -1)
        return torch.cat([visual, self.proprio_encoder((p - self.proprio_mean) / self.proprio_std)], -1)

    @torch.no_grad()
    def rollout(self, context: torch.Tensor, past_actions: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return slide(self._next, context, past_actions, actions)

    def _split(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        s = self.shapes
        n = s.patches * s.visual_dim
        return z[..., :n].reshape(*z.shape[:-1], s.patches, s.visual_dim), z[..., n:]

    def _next(self, window: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        b, t, _ = window.shape
        visual, proprio = self._split(window)
        extra = torch.cat([proprio, self.action_encoder(actions)], -1)
        x = torch.cat([visual, extra[:, :, None].expand(-1, -1, self.shapes.patches, -1)], -1)
        out = self.predictor(x.reshape(b, t * self.shapes.patches, -1)).reshape(b, t, self.shapes.patches, -1)[:, -1]
        d = self.shapes.visual_dim
        # as DINO-WM separates it: visual part per patch, the proprio embedding from the first patch
        return torch.cat([out[..., :d].flatten(1), out[:, 0, d : d + self.shapes.proprio_emb]], -1)

    @property
    def distance_doc(self) -> str:
        """What ``distance`` is, for reports: the planner's cost, which every stage measures in."""
        return f"MSE over patch latents + alpha x proprioception-embedding MSE, alpha = {self.alpha:g} (the planner's cost)"

    def distance(self, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        (va, pa), (vb, pb) = self._split(a), self._split(b)
        return (va - vb).pow(2).mean((-1, -2)) + self.alpha * (pa - pb).pow(2).mean(-1)


def _check_container(path: Path) -> None:
    """Refuse, before a byte is unpickled, every checkpoint container whose pickles would bypass the restricted unpickler.

    Only torch's zip format hands its one pickle (``data.pkl``) to ``pickle_module``. Its legacy (non-zip) format
    unpickles header and storage records with a reader of its own, and a TorchScript archive (``code/``,
    ``constants.pkl``) goes to ``torch.jit.load``, whose ``__setstate__`` methods run at load.
    """
    import zipfile

    if not zipfile.is_zipfile(path):
        raise CheckpointError(f"{path}: refused: not torch's zip checkpoint format (a legacy torch file or a raw pickle "
                              "is unpickled outside the restricted reader); re-save it with torch.save from torch >= 1.6")
    with zipfile.ZipFile(path) as archive:
        names = archive.namelist()
    pickles = [n for n in names if n.endswith(".pkl")]
    if any("/code/" in f"/{n}" or n.endswith("constants.pkl") for n in names):
        raise CheckpointError(f"{path}: refused: a TorchScript archive (its code runs when it loads); DINO-WM saves "
                              "with torch.save")
    if [n.split("/")[-1] for n in pickles] != ["data.pkl"]:
        raise CheckpointError(f"{path}: refused: a torch checkpoint holds one pickle, data.pkl; found {pickles}")


def _hydra_int(text: str, key: str, default: int | None = None) -> int:
    match = re.search(rf"^\s*{key}:\s*(\d+)\s*$", text, re.M)
    if match is None:
        if default is None:
            raise CheckpointError(f"hydra.yaml has no top-level {key}")
        return default
    return int(match.group(1))


def load_run_folder(folder: Path, dinov2: Path, device: str = "cpu", dinov2_cfg: DinoV2Config = DinoV2Config()
                    ) -> OfficialDinoWM:
    """An official DINO-WM run folder with a local DINOv2 state dict (ViT-S/14 by default) for its encoder."""
    hydra, ckpt = folder / "hydra.yaml", folder / "checkpoints" / "model_latest.pth"
    for p in (hydra, ckpt):
        if not p.is_file():
            raise CheckpointError(f"{folder}: an official DINO-WM run folder needs {p.relative_to(folder)}, which is missing")
    try:
        text = hydra.read_text(encoding="utf-8")
    except UnicodeDecodeError as err:
        raise CheckpointError(f"{hydra}: not UTF-8 text ({err.reason} at byte {err.start}); hydra writes UTF-8 YAML") from None
    if _hydra_int(text, "concat_dim", 1) != 1:
        raise CheckpointError(f"{hydra}: concat_dim 0 (action and proprio as extra tokens) is not supported; 1 is")
    _check_container(ckpt)
    try:
        blob = torch.load(ckpt, map_location=device, pickle_module=RestrictedPickle, weights_only=False)
    except pickle.UnpicklingError as err:
        raise CheckpointError(f"{ckpt}: refused: {err}") from None
    except Exception as err:  # a damaged zip or pickle raises many types
        raise CheckpointError(f"{ckpt}: not a readable DINO-WM checkpoint ({type(err).__name__}: {err})") from None
    missing = [k for k in ("predictor", "action_encoder", "proprio_encoder") if not isinstance(blob.get(k), Pickled)]
    if missing:
        raise CheckpointError(f"{ckpt}: no pickled {', '.join(missing)} module(s); keys found: {sorted(blob)}")
    states = {k: state_dict_of(blob[k]) for k in ("predictor", "action_encoder", "proprio_encoder")}
    pred, act, prop = states["predictor"], states["action_encoder"], states["proprio_encoder"]
    try:
        pos = pred["pos_embedding"]
        depth = len({k.split(".")[2] for k in pred if k.startswith("transformer.layers.")})
        qkv = pred["transformer.layers.0.0.to_qkv.weight"]
        encoder = load_dinov2(dinov2, dinov2_cfg, device)
        frames = _hydra_int(text, "num_hist")
        shapes = OfficialShapes(
            patches=pos.shape[1] // frames, frames=frames, dim=pos.shape[2], depth=depth,
            heads=_hydra_int(text, "heads", 16), dim_head=qkv.shape[0] // 3 // _hydra_int(text, "heads", 16),
            mlp=pred["transformer.layers.0.1.net.1.weight"].shape[0], action_in=act["patch_embed.weight"].shape[1],
            action_emb=act["patch_embed.weight"].shape[0], proprio_in=prop["patch_embed.weight"].shape[1],
            proprio_emb=prop["patch_embed.weight"].shape[0], frameskip=_hydra_int(text, "frameskip"),
            visual_dim=encoder.cfg.dim)
    except KeyError as err:
        raise CheckpointError(f"{ckpt}: the predictor lacks {err}, which the official ViTPredictor has") from None
    norms_file = folder / "wmrobust-norms.json"
    norms = {k: np.asarray(v, np.float32) for k, v in json.loads(norms_file.read_text()).items()} if norms_file.is_file() else {}
    model = OfficialDinoWM(shapes, encoder, norms).to(device)
    from ..checkpoint import check_state_dict

    for part, state in (("predictor", pred), ("action_encoder", act), ("proprio_encoder", prop)):
        check_state_dict(ckpt, getattr(model, part), state)
        getattr(model, part).load_state_dict(state)
    model.provenance = {"source": str(folder), "format": "official DINO-WM run folder", "epoch": blob.get("epoch"),
                        "normalisation": "wmrobust-norms.json" if norms else "identity (no wmrobust-norms.json)"}
    model.digest = file_digest(ckpt)
    return model.eval()
