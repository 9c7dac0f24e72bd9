"""The numeric stack: the package versions and settings that decide a run's numbers.

Two records, both plain dicts so they go into task sets, cache keys and reports
unchanged:

* ``simulator()``: mujoco, dm_control, ogbench and the render settings (``--wm-render``;
  the default, fast, gives the record every committed task set and report holds). Replayed
  states and rendered frames depend on these (mujoco 4.0.1 -> 4.1.0 moves both),
  so a task set stores the record it was built with and a run checks its start
  frames against the stored digests before planning.
* ``numerics()``: the simulator record plus torch, numpy and the precision and
  device kind the model computes in: everything a clean-run cache entry and a
  release-gate baseline must share with the run that uses them.
"""

from __future__ import annotations

from importlib import metadata

SIMULATOR_PACKAGES = ("mujoco", "dm_control", "ogbench")
NUMERIC_PACKAGES = ("torch", "numpy", "opencv-python-headless", "scipy")


def _version(name: str) -> str | None:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def simulator(render: str = "fast") -> dict:
    """Versions of the simulator packages and the ``render`` settings (a ``--wm-render`` name) frames are made with."""
    from dataclasses import asdict

    from .envs.render_settings import by_name

    return {name: _version(name) for name in SIMULATOR_PACKAGES} | {"render": asdict(by_name(render))}


def numerics(device: str = "cpu", precision: str = "fp32", render: str = "fast") -> dict:
    """The simulator record (of ``render``), the numeric packages, and how the model computes (precision, device)."""
    return {
        "simulator": simulator(render),
        **{name: _version(name) for name in NUMERIC_PACKAGES},
        "precision": precision,
        "device": device.split(":")[0],
    }


def describe(record: dict | None) -> str:
    """One line naming a simulator record's versions and render settings, for error messages."""
    if not record:
        return "not recorded"
    render = record.get("render") or {}
    parts = [f"{name} {record.get(name)}" for name in SIMULATOR_PACKAGES]
    return ", ".join(parts) + (f", render {render}" if render else "")
