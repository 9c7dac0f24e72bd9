"""DinoWM checkpoints in this project's format (see :mod:`pytest_wmrobust.models.checkpoint`)."""

from __future__ import annotations

from pathlib import Path

from ..checkpoint import load_checkpoint as _load
from ..checkpoint import save_checkpoint as _save
from .architecture import DinoWMConfig
from .model import DinoWM

FORMAT = "pytest-wmrobust/dinowm"


def save_checkpoint(model: DinoWM, path: Path, provenance: dict) -> Path:
    """Write ``model`` atomically to ``path``."""
    return _save(model, path, provenance, FORMAT)


def load_checkpoint(path: Path, device: str = "cpu") -> DinoWM:
    """The DinoWM stored at ``path``; ``CheckpointError`` naming the file and the mismatch otherwise."""
    return _load(path, FORMAT, DinoWMConfig, DinoWM, device)
