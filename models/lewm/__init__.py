"""LeWM: ViT + CLS encoder with a BatchNorm projector, AdaLN-zero predictor, SIGReg; trained end to end.

``load(env=...)`` gives the shipped CPU-size model for that environment
(``models/lewm/<env>.pt``, trained here; provenance in ``<env>.md`` beside it).
``--wm-checkpoint`` also takes a stable-worldmodel LeWM folder (``config.json`` + ``weights.pt`` or
``weights_epoch_N.pt``, or one such file), loaded as upstream's architecture (``upstream.py``).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .model import LeWM
    from .upstream import UpstreamLeWM


def load(env: str, checkpoint: Path | None = None, device: str = "cpu") -> LeWM | UpstreamLeWM:
    """The LeWM for ``env``: shipped weights, a checkpoint file of ours, or a stable-worldmodel folder or file."""
    from ..checkpoint import shipped
    from .checkpoint import load_checkpoint

    return load_checkpoint(checkpoint if checkpoint is not None else shipped("lewm", env), device)
