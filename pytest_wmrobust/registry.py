"""Names the plugin accepts for models and suites, resolvable without heavy imports.

Kept import-light on purpose: option validation at pytest start-up reads these
tables, and the plugin must cost nothing until a run asks for it.
"""

from __future__ import annotations

import re
from pathlib import Path

BUILTIN_MODELS: dict[str, str] = {
    "dinowm": "pytest_wmrobust.models.dinowm:load",
    "lewm": "pytest_wmrobust.models.lewm:load",
}

ENVS: tuple[str, ...] = ("scene-drawer", "cube")
RENDERS: tuple[str, ...] = ("fast", "ogbench")  # --wm-render; ``envs.RENDERS`` holds their settings (checked in tests)
# The ten condition names, in Table 1 order (``degradations.CONDITIONS`` is checked against this in tests).
CONDITIONS: tuple[str, ...] = (
    "low_light",
    "overexposure",
    "motion_blur",
    "transient_occlusion",
    "water_drop",
    "frame_loss",
    "substitution_prior",
    "substitution_current",
    "delay_5",
    "delay_10",
)

_FACTORY = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$")


def model_factory(spec: str) -> str:
    """The ``module:factory`` path for ``--wm`` value ``spec`` (a built-in name or a user's own path)."""
    if spec in BUILTIN_MODELS:
        return BUILTIN_MODELS[spec]
    if _FACTORY.match(spec):
        return spec
    raise ValueError(
        f"unknown world model {spec!r}; allowed: {', '.join(BUILTIN_MODELS)}, or 'package.module:factory' for your own"
    )


def suites_dir() -> Path:
    """Folder holding the shipped suite files (``suites/`` in the repo, inside the package once installed)."""
    from . import suites

    return Path(suites.__file__).parent


def available_suites() -> tuple[str, ...]:
    """Names accepted by ``--suite``: one per ``suites/<name>.py``."""
    return tuple(sorted(p.stem for p in suites_dir().glob("*.py") if not p.stem.startswith("_")))


def suite_path(name: str) -> Path:
    """The test file behind ``--suite=name``; ``ValueError`` naming the allowed suites."""
    if name not in available_suites():
        allowed = ", ".join(available_suites()) or "none shipped yet"
        raise ValueError(f"unknown suite {name!r}; allowed: {allowed}")
    return suites_dir() / f"{name}.py"
