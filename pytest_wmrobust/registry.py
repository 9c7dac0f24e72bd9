"""Names the plugin accepts for models, conditions and suites, resolvable without heavy imports.

Kept import-light on purpose: option validation at pytest start-up reads these
tables, and the plugin must cost nothing until a run asks for it. Besides the
built-ins, an installed package adds a model or a condition by name through the
entry-point groups ``pytest_wmrobust.models`` (``name = "pkg.mod:factory"``) and
``pytest_wmrobust.conditions`` (``name = "pkg.mod:ConditionClass"``); a run can
also name either as ``pkg.mod:attr`` directly. Entry points are read from package
metadata only: nothing is imported until a run uses it.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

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
MODEL_GROUP, CONDITION_GROUP = "pytest_wmrobust.models", "pytest_wmrobust.conditions"


_ADDED: dict[str, dict[str, Any]] = {"condition": {}, "model": {}}  # by ``pytest_wmrobust_add_*`` hooks


def add(kind: str, entries: dict[str, Any] | None) -> None:
    """Names a ``pytest_wmrobust_add_conditions`` / ``_models`` hook returned (a class, or a factory)."""
    builtin = CONDITIONS if kind == "condition" else tuple(BUILTIN_MODELS)
    for name, value in (entries or {}).items():
        if not isinstance(name, str) or not name or name in builtin or is_path(name):
            raise ValueError(f"pytest_wmrobust_add_{kind}s: name {name!r} is taken or not a plain name")
        if not callable(value):
            raise ValueError(f"pytest_wmrobust_add_{kind}s: {name!r} maps to {value!r}, which is not a class/factory")
        _ADDED[kind][name] = value


def added(kind: str, name: str) -> Any:
    """The class or factory a hook added under ``name`` (None if none did)."""
    return _ADDED[kind].get(name)


def installed(group: str) -> dict[str, str]:
    """``name -> "module:attr"`` of the installed packages' entry points in ``group`` (metadata only)."""
    from importlib.metadata import entry_points

    return {ep.name: ep.value for ep in entry_points(group=group)}


def is_path(spec: str) -> bool:
    """Whether ``spec`` has the form ``package.module:attr``."""
    return bool(_FACTORY.match(spec))


def models() -> tuple[str, ...]:
    """Every model name ``--wm`` accepts: the built-ins, then installed and hook-added ones."""
    return tuple(dict.fromkeys([*BUILTIN_MODELS, *installed(MODEL_GROUP), *_ADDED["model"]]))


def model_factory(spec: str) -> str:
    """The ``module:factory`` path for ``--wm`` value ``spec`` (a model name or a user's own path); a name a hook
    added is returned as it is (``wm.load_model`` takes its factory from ``added``)."""
    if spec in BUILTIN_MODELS:  # nothing shadows a built-in
        return BUILTIN_MODELS[spec]
    source = installed(MODEL_GROUP).get(spec)
    if source is not None:
        return source
    if spec in _ADDED["model"] or is_path(spec):
        return spec
    raise ValueError(
        f"unknown world model {spec!r}; allowed: {', '.join(models())}, or 'package.module:factory' for your own"
    )


def conditions() -> tuple[str, ...]:
    """Every condition name ``--wm-conditions`` accepts: the ten, then installed and hook-added ones."""
    return tuple(dict.fromkeys([*CONDITIONS, *installed(CONDITION_GROUP), *_ADDED["condition"]]))


def is_condition(name: str) -> bool:
    """Whether ``--wm-conditions`` accepts ``name``: a known name, a module path, or two of them as ``a+b``."""
    known = conditions()
    parts = name.split("+")
    return len(parts) <= 2 and all(p in known or is_path(p) for p in parts)


def condition_source(name: str) -> str:
    """The ``module:attr`` of a condition that is not built in (an installed name or a path); ``ValueError`` else."""
    source = installed(CONDITION_GROUP).get(name)
    if source is not None and name not in CONDITIONS:  # nothing shadows a built-in
        return source
    if is_path(name):
        return name
    raise ValueError(
        f"unknown condition {name!r}; allowed: {', '.join(conditions())}, or 'package.module:ConditionClass'"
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
