"""LeWM checkpoints: this project's file format, a folder in this project's layout, or a stable-worldmodel folder.

A folder (or a ``.pt`` file in one) whose ``config.json`` is a hydra node with a ``_target_`` is what
stable-worldmodel writes: it loads as the upstream architecture (``upstream_folder``). A folder whose
``config.json`` holds fields of :class:`LeWMConfig` and whose ``weights.pt`` has this project's module names is
the CPU-size architecture (a leading ``model.`` or ``module.`` is stripped); otherwise the error lists the
unknown fields, missing, unexpected and mis-shaped weights. Its action normalisation is read from
``action_mean`` / ``action_std`` in the state dict when present (identity otherwise).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import torch

from pytest_wmrobust.wm import CheckpointError, file_digest

from ..checkpoint import check_state_dict, read_blob
from ..checkpoint import load_checkpoint as _load
from ..checkpoint import save_checkpoint as _save
from .architecture import LeWMConfig
from .model import LeWM
from .upstream import UpstreamLeWM
from .upstream_folder import is_stable_worldmodel, load_stable_worldmodel

FORMAT = "pytest-wmrobust/lewm"
PREFIXES = ("model.", "module.")


def save_checkpoint(model: LeWM, path: Path, provenance: dict) -> Path:
    """Write ``model`` atomically to ``path``, weights in float16 (half the size; planning runs in float32)."""
    return _save(model, path, provenance, FORMAT, dtype=torch.float16)


def load_checkpoint(path: Path, device: str = "cpu") -> LeWM | UpstreamLeWM:
    """The LeWM at ``path`` (our file or a stable-worldmodel folder); ``CheckpointError`` names what does not fit."""
    if is_stable_worldmodel(path):
        return load_stable_worldmodel(path, device)
    if path.is_dir():
        return load_folder(path, device)
    return _load(path, FORMAT, LeWMConfig, LeWM, device)


def load_folder(folder: Path, device: str = "cpu") -> LeWM:
    """A folder in this project's layout: ``config.json`` (:class:`LeWMConfig` fields) + ``weights.pt``."""
    config_path, weights_path = folder / "config.json", folder / "weights.pt"
    for p in (config_path, weights_path):
        if not p.is_file():
            raise CheckpointError(f"{folder}: a stable-worldmodel LeWM folder needs {p.name}, which is missing")
    try:
        raw = json.loads(config_path.read_text())
    except (ValueError, UnicodeDecodeError) as err:
        raise CheckpointError(f"{config_path}: not valid JSON ({err})") from None
    fields = {f.name for f in dataclasses.fields(LeWMConfig)}
    unknown = sorted(set(raw) - fields) if isinstance(raw, dict) else ["<not an object>"]
    if unknown:
        raise CheckpointError(f"{config_path}: fields {unknown} are not LeWM config fields; allowed: {sorted(fields)}")
    state = read_blob(weights_path, device)
    if not isinstance(state, dict):
        raise CheckpointError(f"{weights_path}: expected a state dict, found {type(state).__name__}")
    for prefix in PREFIXES:
        if state and all(k.startswith(prefix) for k in state):
            state = {k[len(prefix) :]: v for k, v in state.items()}
    norms = {k: state.pop(k).cpu().numpy() for k in LeWM.NORMS if k in state}
    model = LeWM(LeWMConfig(**raw), norms or None).to(device)
    check_state_dict(weights_path, model, state, skip=LeWM.NORMS)
    model.load_state_dict(state, strict=False)
    model.provenance = {
        "source": str(folder),
        "format": "stable-worldmodel (weights.pt + config.json)",
        "normalisation": "from weights.pt" if norms else "identity (none in weights.pt)",
    }
    model.digest = file_digest(weights_path)
    return model.eval()
