"""stable-worldmodel LeWM folders, read without running their code: ``config.json`` + one weights file.

What upstream writes (``stable_worldmodel.wm.utils.save_pretrained``): ``torch.save(model.state_dict())`` as
``weights.pt``, or as ``weights_epoch_N.pt`` from the training script's per-epoch callback, and ``config.json``,
the hydra node ``cfg.model`` (``_target_`` ``stable_worldmodel.wm.lewm.LeWM`` with ``encoder``, ``predictor``,
``action_encoder``, ``projector``, ``pred_proj``). Here the config is read as data: every ``_target_`` must be
one this module re-implements (``upstream.py``), every field one it knows, and the shapes must chain; what
upstream ignores at inference (dropout, ``pretrained``, initialisation, extra ``LeWM`` keyword arguments) is
listed in the provenance. The weights load with torch's ``weights_only`` unpickler, after refusing anything but
torch's zip format holding one pickle (a legacy or TorchScript file is refused before a byte is unpickled).
ViT key names of transformers 4.x (``encoder.layer.N.attention.attention.query``, as in the published
checkpoints) are renamed to 5.x's (``layers.N.attention.q_proj``). Like upstream's ``load_pretrained``, a folder
must hold exactly one ``.pt`` file; give a file path to choose among several. Actions are normalised with an
optional ``wmrobust-norms.json`` (``action_mean``/``action_std`` over the 5-D env action, as upstream's scaler,
or over the whole block); identity without it.
"""

from __future__ import annotations

import hashlib
import json
import pickle
import re
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pytest_wmrobust.wm import CheckpointError, file_digest

from ..checkpoint import check_container, check_state_dict
from .upstream import ENV_ACTION_DIM, MLPShape, UpstreamLeWM, UpstreamShapes

NORMS_FILE = "wmrobust-norms.json"
LEWM = ("stable_worldmodel.wm.lewm.LeWM", "stable_worldmodel.wm.lewm.lewm.LeWM", "stable_worldmodel.wm.LeWM")
VIT = ("stable_pretraining.backbone.utils.vit_hf", "stable_pretraining.backbone.vit_hf")
PREDICTOR, EMBEDDER, MLP = (f"stable_worldmodel.wm.lewm.module.{n}" for n in ("Predictor", "Embedder", "MLP"))
NORM_FNS = {
    "torch.nn.BatchNorm1d": "batch",
    "torch.nn.modules.batchnorm.BatchNorm1d": "batch",
    "torch.nn.LayerNorm": "layer",
    "torch.nn.modules.normalization.LayerNorm": "layer",
}
GELU = ("torch.nn.GELU", "torch.nn.modules.activation.GELU")
VIT_SIZES = {
    "tiny": (192, 12, 3),
    "small": (384, 12, 6),
    "base": (768, 12, 12),
    "large": (1024, 24, 16),
    "huge": (1280, 32, 16),
}  # stable-pretraining's vit_hf: hidden size, layers, heads
UNUSED = {
    "dropout",
    "emb_dropout",
    "pretrained",
    "hidden_dropout_prob",
    "attention_probs_dropout_prob",
    "initializer_range",
    "encoder_stride",
    "pooler_output_size",
    "pooler_act",
    "momentum",
}  # no effect at inference
_MISSING = object()
V4_KEYS = [  # transformers 4.x ViTModel names -> 5.x
    (
        re.compile(r"^encoder\.encoder\.layer\.(\d+)\.attention\.attention\.(q)uery\."),
        r"encoder.layers.\1.attention.\2_proj.",
    ),
    (
        re.compile(r"^encoder\.encoder\.layer\.(\d+)\.attention\.attention\.(k)ey\."),
        r"encoder.layers.\1.attention.\2_proj.",
    ),
    (
        re.compile(r"^encoder\.encoder\.layer\.(\d+)\.attention\.attention\.(v)alue\."),
        r"encoder.layers.\1.attention.\2_proj.",
    ),
    (
        re.compile(r"^encoder\.encoder\.layer\.(\d+)\.attention\.output\.dense\."),
        r"encoder.layers.\1.attention.o_proj.",
    ),
    (re.compile(r"^encoder\.encoder\.layer\.(\d+)\.intermediate\.dense\."), r"encoder.layers.\1.mlp.fc1."),
    (re.compile(r"^encoder\.encoder\.layer\.(\d+)\.output\.dense\."), r"encoder.layers.\1.mlp.fc2."),
    (re.compile(r"^encoder\.encoder\.layer\.(\d+)\.(layernorm_before|layernorm_after)\."), r"encoder.layers.\1.\2."),
]


class _Node:
    """One hydra node of ``config.json``: typed reads, with every problem and unread key collected."""

    def __init__(self, raw: Any, where: str, problems: list[str], ignored: list[str]) -> None:
        self.where, self.problems, self.ignored = where, problems, ignored
        self.raw = raw if isinstance(raw, dict) else {}
        self.read: set[str] = {"_target_"}
        if not isinstance(raw, dict):
            problems.append(f"{where}: expected an object, found {type(raw).__name__}")

    def target(self, allowed: tuple[str, ...]) -> bool:
        found = self.raw.get("_target_")
        if found not in allowed:
            self.problems.append(f"{self.where}._target_ {found!r}: this plugin reads {' or '.join(allowed)}")
            return False
        return True

    def get(self, key: str, kind: type, default: Any = _MISSING) -> Any:
        self.read.add(key)
        if key not in self.raw or (self.raw[key] is None and default is None):
            if default is _MISSING:
                self.problems.append(f"{self.where}.{key}: missing (upstream requires it)")
            return default
        value = self.raw[key]
        ok = (
            isinstance(value, bool)
            if kind is bool
            else (
                isinstance(value, (int, float)) and not isinstance(value, bool)
                if kind is float
                else isinstance(value, kind) and not isinstance(value, bool)
            )
        )
        if not ok:
            self.problems.append(f"{self.where}.{key}: expected {kind.__name__}, found {value!r}")
            return None if default is _MISSING else default
        if kind is int and value <= 0:
            self.problems.append(f"{self.where}.{key}: {value} must be positive")
        return float(value) if kind is float else value

    def finish(self, unused: set[str] | frozenset[str] = frozenset()) -> None:
        """Unknown keys are problems; keys upstream ignores at inference are recorded as ignored."""
        for key in sorted(set(self.raw) - self.read):
            if key in unused:
                self.ignored.append(f"{self.where}.{key}")
            elif key.startswith("_"):
                self.problems.append(f"{self.where}.{key}: hydra option not supported here (only _target_)")
            else:
                self.problems.append(
                    f"{self.where}.{key}: not a field this plugin knows for {self.raw.get('_target_')}"
                )


def _partial(
    raw: Any, where: str, allowed: dict | tuple, problems: list[str], ignored: list[str], extra: tuple[str, ...] = ()
) -> tuple[str | None, dict]:
    """A ``_partial_: true`` node naming one of ``allowed``; its target and its extra fields."""
    node = _Node(raw, where, problems, ignored)
    if not node.target(tuple(allowed)):
        return None, {}
    node.read.add("_partial_")
    if node.raw.get("_partial_") is not True:
        problems.append(f"{where}._partial_: must be true (upstream calls it with the hidden size)")
    fields = {k: node.get(k, float) for k in extra if k in node.raw}
    node.finish(UNUSED)
    return node.raw.get("_target_"), fields


def _mlp(raw: Any, where: str, problems: list[str], ignored: list[str]) -> MLPShape | None:
    if raw is None:
        return None  # LeWM uses nn.Identity
    node = _Node(raw, where, problems, ignored)
    node.target((MLP,))
    d_in, hidden = node.get("input_dim", int), node.get("hidden_dim", int)
    d_out = node.get("output_dim", int, None) or d_in
    norm, eps = "layer", 1e-5  # MLP's default norm_fn is nn.LayerNorm
    node.read.update({"norm_fn", "act_fn"})
    if "norm_fn" in node.raw:
        if node.raw["norm_fn"] is None:
            norm = "none"
        else:
            target, fields = _partial(node.raw["norm_fn"], f"{where}.norm_fn", NORM_FNS, problems, ignored, ("eps",))
            norm, eps = NORM_FNS.get(target or "", norm), fields.get("eps", eps)
    if "act_fn" in node.raw:  # default nn.GELU; upstream calls it, so null fails there too
        _partial(node.raw["act_fn"], f"{where}.act_fn", GELU, problems, ignored)
    node.finish(UNUSED)
    return MLPShape(d_in, hidden, d_out, norm, eps) if None not in (d_in, hidden, d_out) else None


def parse_config(raw: Any, path: Path) -> tuple[UpstreamShapes, list[str]]:
    """The LeWM shapes ``raw`` (``config.json``) describes, and what is ignored; one error lists every problem."""
    problems: list[str] = []
    ignored: list[str] = []
    top = _Node(raw, "config", problems, ignored)
    if not top.target(LEWM):
        raise CheckpointError(f"{path}: not a stable-worldmodel LeWM: {problems[0]}")
    enc = _Node(top.raw.get("encoder"), "encoder", problems, ignored)
    enc.target(VIT)
    size = enc.get("size", str, "tiny")
    dims = VIT_SIZES.get(size)
    if dims is None:
        problems.append(f"encoder.size {size!r}: allowed {sorted(VIT_SIZES)}")
        dims = VIT_SIZES["tiny"]
    vit_dim = enc.get("hidden_size", int, dims[0])
    vit_heads = enc.get("num_attention_heads", int, dims[2])
    vit = {
        "image_size": enc.get("image_size", int, 224),
        "patch_size": enc.get("patch_size", int, 16),
        "vit_dim": vit_dim,
        "vit_depth": enc.get("num_hidden_layers", int, dims[1]),
        "vit_heads": vit_heads,
        "vit_mlp": enc.get("intermediate_size", int, dims[0] * 4),  # vit_hf sets 4 x the size's width before kwargs
        "vit_eps": enc.get("layer_norm_eps", float, 1e-12),
        "qkv_bias": enc.get("qkv_bias", bool, True),
        "mask_token": enc.get("use_mask_token", bool, True),
    }
    if enc.get("hidden_act", str, "gelu") not in ("gelu", None):
        problems.append(f"encoder.hidden_act {enc.raw['hidden_act']!r}: only 'gelu' (the ViT default) is implemented")
    if enc.get("num_channels", int, 3) not in (3, None):
        problems.append(f"encoder.num_channels {enc.raw['num_channels']!r}: frames are RGB, 3 channels")
    enc.finish(UNUSED)
    pred = _Node(top.raw.get("predictor"), "predictor", problems, ignored)
    pred.target((PREDICTOR,))
    input_dim = pred.get("input_dim", int)
    p = {
        "frames": pred.get("num_frames", int),
        "depth": pred.get("depth", int),
        "heads": pred.get("heads", int),
        "dim_head": pred.get("dim_head", int, 64),
        "mlp_dim": pred.get("mlp_dim", int),
        "input_dim": input_dim,
        "hidden_dim": pred.get("hidden_dim", int),
        "output_dim": pred.get("output_dim", int, None) or input_dim,
    }
    pred.finish(UNUSED)
    act = _Node(top.raw.get("action_encoder"), "action_encoder", problems, ignored)
    act.target((EMBEDDER,))
    a = {
        "action_input": act.get("input_dim", int, 10),
        "action_smoothed": act.get("smoothed_dim", int, 10),
        "action_emb": act.get("emb_dim", int, 10),
        "action_mlp_scale": act.get("mlp_scale", int, 4),
    }
    act.finish(UNUSED)
    projector = _mlp(top.raw.get("projector"), "projector", problems, ignored)
    pred_proj = _mlp(top.raw.get("pred_proj"), "pred_proj", problems, ignored)
    top.read.update({"encoder", "predictor", "action_encoder", "projector", "pred_proj"})
    for key in sorted(set(top.raw) - top.read):  # LeWM(**kwargs) swallows them
        (
            problems.append(f"config.{key}: hydra option not supported here (only _target_)")
            if key.startswith("_")
            else ignored.append(f"config.{key}")
        )
    if problems:
        raise CheckpointError(
            f"{path}: does not describe a stable-worldmodel LeWM this plugin can run: " + "; ".join(problems)
        )
    s = UpstreamShapes(**vit, **p, **a, projector=projector, pred_proj=pred_proj)
    _check_chain(s, path)
    return s, ignored


def _check_chain(s: UpstreamShapes, path: Path) -> None:
    """The sizes that upstream would only trip over at run time, checked at load."""
    emb = s.embed_dim
    predicted = s.pred_proj.output_dim if s.pred_proj else s.output_dim
    bad = [
        msg
        for ok, msg in [
            (
                s.vit_dim % s.vit_heads == 0,
                f"encoder.hidden_size {s.vit_dim} is not divisible by num_attention_heads {s.vit_heads}",
            ),
            (
                s.image_size >= s.patch_size,
                f"encoder.image_size {s.image_size} is smaller than patch_size {s.patch_size}",
            ),
            (
                not s.projector or s.projector.input_dim == s.vit_dim,
                f"projector.input_dim {s.projector and s.projector.input_dim} != encoder.hidden_size {s.vit_dim}",
            ),
            (s.input_dim == emb, f"predictor.input_dim {s.input_dim} != the embedding size {emb}"),
            (
                s.action_emb == s.input_dim,
                f"action_encoder.emb_dim {s.action_emb} != predictor.input_dim {s.input_dim}",
            ),
            (
                not s.pred_proj or s.pred_proj.input_dim == s.output_dim,
                f"pred_proj.input_dim {s.pred_proj and s.pred_proj.input_dim} != predictor.output_dim {s.output_dim}",
            ),
            (
                predicted == emb,
                f"predictions have {predicted} dims but embeddings {emb} (rollouts feed one into the other)",
            ),
            (
                s.action_input % ENV_ACTION_DIM == 0,
                (
                    f"action_encoder.input_dim {s.action_input} is not frameskip x {ENV_ACTION_DIM} (the envs' action: "
                    "dx, dy, dz, dyaw, gripper)"
                ),
            ),
        ]
        if not ok
    ]
    if bad:
        raise CheckpointError(f"{path}: the shapes do not chain: " + "; ".join(bad))


def is_stable_worldmodel(path: Path) -> bool:
    """Whether ``path`` (a folder, or a ``.pt`` file in one) has a hydra ``config.json`` (a ``_target_`` at its top)."""
    config = (path if path.is_dir() else path.parent) / "config.json"
    try:
        raw = json.loads(config.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(raw, dict) and "_target_" in raw


def _weights_file(path: Path) -> Path:
    if path.is_file():
        return path
    if not path.is_dir():
        raise CheckpointError(f"checkpoint {path} does not exist")
    found = sorted(path.glob("*.pt"))
    if len(found) == 1:
        return found[0]
    if not found:
        raise CheckpointError(
            f"{path}: a stable-worldmodel LeWM folder needs its weights file (weights.pt from "
            "save_pretrained, or weights_epoch_N.pt from the training callback); none is there"
        )
    raise CheckpointError(
        f"{path}: holds {len(found)} weights files {[p.name for p in found]}; as stable-worldmodel's "
        f"load_pretrained, name one: --wm-checkpoint {path / found[-1].name}"
    )


def read_state_dict(path: Path) -> dict[str, torch.Tensor]:
    """The tensors of a ``torch.save``d state dict; all but torch's zip format with one pickle is refused unread."""
    check_container(path, "stable-worldmodel's save_pretrained")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as err:  # torch's message goes on to suggest weights_only=False: not here
        why = re.search(r"WeightsUnpickler error: (.*?)(?= Please use|\n|$)", str(err))
        raise CheckpointError(
            f"{path}: refused: {why.group(1) if why else err} (a state dict holds tensors and plain containers only)"
        ) from None
    except Exception as err:  # torch raises many types for a damaged or disallowed file
        raise CheckpointError(f"{path}: not a readable state dict ({type(err).__name__}: {err})") from None
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise CheckpointError(
            f"{path}: expected a state dict of tensors (model.state_dict()), found {type(state).__name__}"
        )
    return state


def rename_vit_keys(state: dict[str, torch.Tensor], path: Path) -> tuple[dict[str, torch.Tensor], str]:
    """``state`` with transformers 4.x ViT names as 5.x's, and which generation it was written by."""
    old = any(k.startswith("encoder.encoder.layer.") for k in state)
    new = any(k.startswith("encoder.layers.") for k in state)
    if old and new:
        raise CheckpointError(
            f"{path}: mixes transformers 4.x (encoder.encoder.layer.N) and 5.x (encoder.layers.N) ViT key names"
        )
    if not old:
        return state, "transformers 5.x (encoder.layers.N.attention.q_proj)"
    out = {}
    for key, value in state.items():
        for pattern, repl in V4_KEYS:
            key = pattern.sub(repl, key)
        out[key] = value
    return out, "transformers 4.x (encoder.encoder.layer.N.attention.attention.query), renamed"


def read_norms(folder: Path, block: int) -> dict[str, np.ndarray]:
    """``wmrobust-norms.json``'s action mean/std as (block,) arrays (5 values are tiled over the frameskip)."""
    path = folder / NORMS_FILE
    if not path.is_file():
        return {}
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as err:
        raise CheckpointError(f"{path}: not valid JSON ({err})") from None
    keys = ("action_mean", "action_std")
    if not isinstance(raw, dict) or set(raw) != set(keys):
        raise CheckpointError(
            f"{path}: needs exactly {list(keys)}, found {sorted(raw) if isinstance(raw, dict) else raw!r}"
        )
    out = {}
    for key in keys:
        try:
            value = np.asarray(raw[key], np.float64)
        except (TypeError, ValueError):
            raise CheckpointError(f"{path}: {key} must be a list of numbers, found {raw[key]!r}") from None
        if value.shape not in ((ENV_ACTION_DIM,), (block,)):
            raise CheckpointError(
                f"{path}: {key} has shape {value.shape}; allowed ({ENV_ACTION_DIM},) per env action "
                f"dimension (stable-worldmodel's scaler) or ({block},) per action-block entry"
            )
        if not np.all(np.isfinite(value)) or (key == "action_std" and not np.all(value > 0)):
            raise CheckpointError(
                f"{path}: {key} must be finite{' and positive' if key == 'action_std' else ''}: {value.tolist()}"
            )
        out[key] = np.tile(value, block // value.size).astype(np.float32)
    return out


def load_stable_worldmodel(path: Path, device: str = "cpu") -> UpstreamLeWM:
    """The LeWM of a stable-worldmodel folder (or a ``.pt`` file in it); ``CheckpointError`` names what does not fit."""
    folder = path if path.is_dir() else path.parent
    config_path = folder / "config.json"
    try:
        raw = json.loads(config_path.read_text(encoding="utf-8"))
    except OSError:
        raise CheckpointError(
            f"{folder}: a stable-worldmodel LeWM folder needs config.json, which is missing"
        ) from None
    except (ValueError, UnicodeDecodeError) as err:
        raise CheckpointError(f"{config_path}: not valid JSON ({err})") from None
    weights = _weights_file(path)
    shapes, ignored = parse_config(raw, config_path)
    state, generation = rename_vit_keys(read_state_dict(weights), weights)
    norms = read_norms(folder, shapes.action_input)
    model = UpstreamLeWM(shapes, norms)
    check_state_dict(weights, model.nets, state)
    model.nets.load_state_dict(state)
    model.to(device)
    parts = [file_digest(config_path), file_digest(weights)] + ([file_digest(folder / NORMS_FILE)] if norms else [])
    model.digest = hashlib.sha256("\n".join(parts).encode()).hexdigest()
    model.provenance = {
        "source": str(weights),
        "format": f"stable-worldmodel LeWM folder (config.json + {weights.name})",
        "key_names": generation,
        "frameskip": model.frameskip,
        "history": model.history,
        "preprocessing": f"[0, 1], ImageNet mean/std, bilinear antialiased resize to {shapes.image_size} px",
        "normalisation": NORMS_FILE if norms else f"identity (no {NORMS_FILE})",
        "ignored": ignored + (["encoder.embeddings.mask_token (masking is for training)"] if shapes.mask_token else []),
    }
    return model.eval()
