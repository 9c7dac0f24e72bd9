"""What an official DINO-WM run folder's text files say: ``hydra.yaml`` (train.py's resolved config) and
``wmrobust-norms.json`` (the dataset's statistics, which DINO-WM keeps with its data, not in the run)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pytest_wmrobust.wm import CheckpointError

REQUIRED = ("frameskip", "num_hist", "img_size", "predictor.heads")
OPTIONAL = ("predictor.dim_head", "predictor.depth", "action_emb_dim", "proprio_emb_dim")
# fields whose other values make a model this loader does not implement: (the value it reads, what another means)
FIXED = {
    "concat_dim": ("1", "action and proprio as extra tokens"),
    "num_action_repeat": ("1", "repeated action embeddings"),
    "num_proprio_repeat": ("1", "repeated proprio embeddings"),
    "encoder.feature_key": ("x_norm_patchtokens", "a CLS-token encoder"),
    "has_predictor": ("true", "a decoder-only run, nothing to plan with"),
    "model.train_encoder": ("false", "a fine-tuned encoder inside the checkpoint"),
}


def yaml_scalars(text: str) -> dict[str, str]:
    """The scalar fields of block-style YAML as ``OmegaConf.to_yaml`` writes it, by dotted key (list items skipped)."""
    fields: dict[str, str] = {}
    parents: list[tuple[int, str]] = []
    for line in text.splitlines():
        body = line.rstrip()
        stripped = body.lstrip()
        if not stripped or stripped.startswith(("#", "-")) or ":" not in stripped:
            continue
        indent = len(body) - len(stripped)
        key, _, value = stripped.partition(":")
        while parents and parents[-1][0] >= indent:
            parents.pop()
        key = key.strip().strip("'\"")
        if value.strip():
            fields[".".join([p for _, p in parents] + [key])] = value.strip().strip("'\"")
        else:
            parents.append((indent, key))
    return fields


@dataclass(frozen=True)
class RunConfig:
    """The ``hydra.yaml`` fields the loader builds from (``None``: not in the file)."""

    frameskip: int
    num_hist: int
    img_size: int
    heads: int
    dim_head: int | None
    depth: int | None
    action_emb: int | None
    proprio_emb: int | None


def read_hydra(path: Path) -> tuple[RunConfig | None, list[str]]:
    """``hydra.yaml``'s fields, and each way they do not fit (``None`` when a required field is missing or bad)."""
    try:
        fields = yaml_scalars(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as err:
        raise CheckpointError(
            f"{path}: not UTF-8 text ({err.reason} at byte {err.start}); hydra writes UTF-8 YAML"
        ) from None
    problems, ints = [], {}
    for key in REQUIRED + OPTIONAL:
        value = fields.get(key)
        if value is None:
            if key in REQUIRED:
                problems.append(f"hydra.yaml has no {key}")
        elif value.isdigit() and int(value) > 0:
            ints[key] = int(value)
        else:
            problems.append(f"hydra.yaml {key}: {value!r} is not a positive integer")
    for key, (wanted, meaning) in FIXED.items():
        if key in fields and fields[key].lower() != wanted:
            problems.append(f"hydra.yaml {key}: {fields[key]} ({meaning}) is not supported; {wanted} is")
    if any(k not in ints for k in REQUIRED):
        return None, problems
    return RunConfig(
        ints["frameskip"], ints["num_hist"], ints["img_size"], ints["predictor.heads"], *(ints.get(k) for k in OPTIONAL)
    ), problems


def read_norms(path: Path, frameskip: int, action_in: int, proprio_in: int) -> dict[str, np.ndarray]:
    """The statistics in DINO-WM's shape (action per env-action dimension, expanded over the frameskip block, or
    per block entry; proprio per dimension); ``CheckpointError`` listing every key or shape that does not fit."""
    env_action = action_in // frameskip
    allowed = {"action": sorted({env_action, action_in}), "proprio": [proprio_in]}
    expected = (
        f"expected action_mean, action_std of length {' or '.join(map(str, allowed['action']))} (per env "
        f"action dimension, or per entry of a {frameskip}-step block) and proprio_mean, proprio_std of length "
        f"{proprio_in}, stds > 0"
    )
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise CheckpointError(f"{path}: not JSON ({err}); {expected}") from None
    if not isinstance(raw, dict):
        raise CheckpointError(f"{path}: a JSON {type(raw).__name__}, not an object; {expected}")
    keys = ("action_mean", "action_std", "proprio_mean", "proprio_std")
    problems = [f"unknown key {k!r}" for k in sorted(set(raw) - set(keys))]
    problems += [f"no {k}" for k in keys if k not in raw]
    norms = {}
    for key in (k for k in keys if k in raw):
        try:
            value = np.asarray(raw[key], dtype=np.float64)
        except (TypeError, ValueError):
            problems.append(f"{key}: not a list of numbers")
            continue
        sizes = allowed[key.split("_")[0]]
        if value.ndim != 1 or value.size not in sizes:
            problems.append(f"{key}: shape {value.shape}, allowed {' or '.join(f'({n},)' for n in sizes)}")
        elif not np.isfinite(value).all() or (key.endswith("std") and (value <= 0).any()):
            problems.append(
                f"{key}: {value.tolist()} has entries that are not finite{' or not > 0' * key.endswith('std')}"
            )
        else:
            norms[key] = np.tile(value, action_in // value.size) if key.startswith("action") else value
    if problems:
        raise CheckpointError(f"{path}: {'; '.join(problems)}; {expected}")
    return {k: v.astype(np.float32) for k, v in norms.items()}
