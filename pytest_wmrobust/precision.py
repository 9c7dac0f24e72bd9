"""The precision a model's rollouts compute in (``--wm-precision``), resolved once per model and recorded.

``auto`` gives bf16 where the CPU has AMX matrix units (bf16 products several times faster than fp32 there) and
the model offers it, fp32 anywhere else. Encoding stays fp32 in every case. The resolved name goes into the run's
numerics, so cache entries, reports and release-gate baselines of the two precisions never mix.
"""

from __future__ import annotations

from typing import Any

PRECISIONS = ("auto", "fp32", "bf16")  # --wm-precision; what a run records is fp32 or bf16


def has_amx() -> bool:
    """Whether this CPU has AMX tiles (torch's own run-time check; False where torch cannot tell)."""
    import torch

    check = getattr(torch.cpu, "_is_amx_tile_supported", None)
    return bool(check and check())


def offers_bf16(model: Any) -> bool:
    """Whether a model can roll out in bf16: it has ``compute_in(precision)`` (the shipped models do)."""
    return callable(getattr(model, "compute_in", None))


def resolve(asked: str, model: Any, device: str) -> str:
    """``fp32`` or ``bf16`` for ``--wm-precision=asked`` on this model and device; bf16 a model lacks is an error."""
    if asked not in PRECISIONS:
        raise ValueError(f"--wm-precision={asked!r}: allowed {', '.join(PRECISIONS)}")
    if asked == "fp32":
        return "fp32"
    if asked == "bf16":
        if not offers_bf16(model):
            raise ValueError(
                f"--wm-precision=bf16: model {getattr(model, 'name', model)!r} has no compute_in(precision) "
                "method, so it rolls out in fp32 only; run with --wm-precision fp32 (or auto)"
            )
        return "bf16"
    return "bf16" if offers_bf16(model) and device.split(":")[0] == "cpu" and has_amx() else "fp32"


def apply(model: Any, precision: str) -> None:
    """Make ``model`` roll out in the resolved ``precision`` (fp32 leaves it as loaded)."""
    if precision == "bf16":
        model.compute_in("bf16")
