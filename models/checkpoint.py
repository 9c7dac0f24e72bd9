"""Reading and writing the shipped models' checkpoints, with errors that say what does not fit.

Format: a ``torch.save`` dict with ``format`` (e.g. "pytest-wmrobust/dinowm"),
``version``, ``config`` (every shape), ``state_dict``, ``norms`` and
``provenance``; loaded with ``weights_only=True`` (no code runs on load).
A model stored this way has ``cfg`` (a dataclass), ``NORMS`` (its buffer names)
and is built as ``Model(cfg, norms)``.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import torch
from torch import nn

from pytest_wmrobust.atomic import write_bytes_atomic
from pytest_wmrobust.wm import CheckpointError, file_digest

if TYPE_CHECKING:
    from .dinowm.model import DinoWM
    from .lewm.model import LeWM

Stored = TypeVar("Stored", "DinoWM", "LeWM")  # the models kept in this format

VERSION = 1


def shipped_path(model: str, env: str) -> Path:
    """Where the shipped weights of ``model`` (``dinowm``, ``lewm``) for ``env`` live: ``models/<model>/<env>.pt``."""
    return Path(__file__).parent / model / f"{env}.pt"


def shipped(model: str, env: str) -> Path:
    """The shipped weights of ``model`` for ``env``; ``CheckpointError`` naming what is shipped if absent."""
    path = shipped_path(model, env)
    if not path.exists():
        names = sorted(p.stem for p in path.parent.glob("*.pt"))
        raise CheckpointError(
            f"no shipped {model} weights for env {env!r} ({path} missing); shipped: {names or 'none'}"
        )
    return path


def save_checkpoint(
    model: DinoWM | LeWM, path: Path, provenance: dict, fmt: str, dtype: torch.dtype | None = None
) -> Path:
    """Write ``model`` (config, weights, normalisation, provenance) atomically to ``path``.

    ``dtype`` (e.g. float16) stores floating weights smaller; loading casts them back into the model's float32.
    """
    norms = {k: getattr(model, k).detach().cpu().clone() for k in model.NORMS}
    state = {
        k: v.to(dtype) if dtype is not None and v.is_floating_point() else v
        for k, v in model.state_dict().items()
        if k not in norms
    }
    blob = {
        "format": fmt,
        "version": VERSION,
        "config": model.cfg.to_dict(),
        "state_dict": state,
        "norms": norms,
        "provenance": provenance,
    }
    buf = io.BytesIO()
    torch.save(blob, buf)
    return write_bytes_atomic(path, buf.getvalue())


def read_blob(path: Path, device: str = "cpu") -> Any:
    """``torch.load(weights_only=True)`` of ``path``, or ``CheckpointError`` naming the file."""
    if path.is_dir():
        raise CheckpointError(
            f"checkpoint {path} is a folder, but holds neither an official DINO-WM run (hydra.yaml) "
            "nor a stable-worldmodel LeWM (config.json + weights); give a checkpoint file or such a folder"
        )
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    try:
        return torch.load(path, map_location=device, weights_only=True)
    except Exception as err:  # torch raises many types for a damaged file
        raise CheckpointError(f"{path}: not a readable torch checkpoint ({type(err).__name__}: {err})") from None


def check_container(path: Path, saver: str) -> None:
    """Refuse, before a byte is unpickled, every checkpoint container whose pickles bypass the restricted unpickler.

    Only torch's zip format hands its one pickle (``data.pkl``) to ``pickle_module``. Its legacy (non-zip) format
    unpickles header and storage records with a reader of its own, and a TorchScript archive (``code/``,
    ``constants.pkl``) goes to ``torch.jit.load``, whose ``__setstate__`` methods run at load. ``saver`` says what
    wrote the expected file, for the message.
    """
    import zipfile

    if not zipfile.is_zipfile(path):
        raise CheckpointError(
            f"{path}: refused: not torch's zip checkpoint format (a legacy torch file or a raw pickle "
            f"would be unpickled outside the restricted reader); {saver} writes the zip format"
        )
    with zipfile.ZipFile(path) as archive:
        names = archive.namelist()
    if any("/code/" in f"/{n}" or n.endswith("constants.pkl") for n in names):
        raise CheckpointError(f"{path}: refused: a TorchScript archive (its code runs when it loads); {saver} is not")
    pickles = [n for n in names if n.endswith(".pkl")]
    if [n.split("/")[-1] for n in pickles] != ["data.pkl"]:
        raise CheckpointError(f"{path}: refused: a torch checkpoint holds one pickle, data.pkl; found {pickles}")


def check_state_dict(path: Path, model: nn.Module, found: dict[str, torch.Tensor], skip: tuple[str, ...] = ()) -> None:
    """``CheckpointError`` listing missing, unexpected and mis-shaped weights of ``found`` against ``model``."""
    expected = {k: tuple(v.shape) for k, v in model.state_dict().items() if k not in skip}
    shapes = {k: tuple(v.shape) for k, v in found.items()}
    if expected == shapes:
        return
    missing, extra = sorted(expected.keys() - shapes.keys()), sorted(shapes.keys() - expected.keys())
    wrong = [
        f"{k}: expected {expected[k]}, found {shapes[k]}"
        for k in sorted(expected.keys() & shapes.keys())
        if expected[k] != shapes[k]
    ]
    raise CheckpointError(
        f"{path}: weights do not fit the {type(model).__name__} architecture {getattr(model, 'cfg', '')}; "
        f"missing {missing[:5]}, unexpected {extra[:5]}, shape mismatches {wrong[:5]}"
    )


def load_checkpoint(path: Path, fmt: str, config_cls: type, model_cls: type[Stored], device: str = "cpu") -> Stored:
    """The model stored at ``path`` in format ``fmt``; ``CheckpointError`` naming the file and the mismatch."""
    blob = read_blob(path, device)
    if not isinstance(blob, dict) or blob.get("format") != fmt:
        found = blob.get("format") if isinstance(blob, dict) else type(blob).__name__
        raise CheckpointError(f"{path}: expected a {fmt!r} checkpoint, found format {found!r}")
    if blob.get("version") != VERSION:
        raise CheckpointError(f"{path}: checkpoint version {blob.get('version')}, this package reads {VERSION}")
    try:
        cfg = config_cls(**blob["config"])
    except TypeError as err:
        raise CheckpointError(f"{path}: config does not describe a {model_cls.__name__} ({err})") from None
    model = model_cls(cfg, {k: v.cpu().numpy() for k, v in blob["norms"].items()}).to(device)
    check_state_dict(path, model, blob["state_dict"], skip=model_cls.NORMS)
    model.load_state_dict(blob["state_dict"], strict=False)
    model.provenance = blob.get("provenance", {})
    data = model.provenance.get("data") if isinstance(model.provenance, dict) else None
    model.trained_env = data.get("env") if isinstance(data, dict) else None  # checked against the run's env on load
    model.digest = file_digest(path)
    return model.eval()
