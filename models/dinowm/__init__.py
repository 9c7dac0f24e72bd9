"""DINO-WM: frozen patch-token ViT encoder, frame-causal ViT predictor, patch-latent MSE cost.

``load(env=...)`` gives the shipped CPU-size model for that environment
(``models/dinowm/<env>.pt``, trained here; its provenance in ``<env>.md`` beside it).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from pytest_wmrobust.wm import CheckpointError

if TYPE_CHECKING:
    from .model import DinoWM
    from .official import OfficialDinoWM


def load(env: str, checkpoint: Path | None = None, device: str = "cpu") -> DinoWM | OfficialDinoWM:
    """The DINO-WM for ``env``: shipped weights, a file of ours, or an official run folder (``hydra.yaml`` inside).

    An official folder needs DINOv2 ViT-S/14 weights: ``dinov2_vits14.pth`` in the folder, or the file named by
    the environment variable ``WMROBUST_DINOV2``.
    """
    from ..checkpoint import shipped
    from .checkpoint import load_checkpoint

    if checkpoint is not None and (checkpoint / "hydra.yaml").is_file():
        import os

        from .official import load_run_folder

        dinov2 = checkpoint / "dinov2_vits14.pth"
        if not dinov2.is_file():
            dinov2 = Path(os.environ.get("WMROBUST_DINOV2", dinov2))
        if not dinov2.is_file():
            raise CheckpointError(
                f"{checkpoint}: an official DINO-WM run needs DINOv2 ViT-S/14 weights: put "
                "dinov2_vits14.pth in the folder or name the file in WMROBUST_DINOV2"
            )
        return load_run_folder(checkpoint, dinov2, device)
    return load_checkpoint(checkpoint if checkpoint is not None else shipped("dinowm", env), device)
