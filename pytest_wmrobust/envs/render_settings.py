"""Fixed render settings applied to OGBench's MJCF before its first compile, identical for every condition.

OGBench's default quality costs ~200 ms per frame on a CPU; shadows, multisampling and the
robot's dense meshes are the cost. Physics is untouched: only visual geoms get simplified
meshes, and bodies whose inertia came from those meshes are pinned to the original values.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mujoco
from dm_control import mjcf
from ogbench.manipspace import mjcf_utils

from .meshes import simplified_obj

ROBOT_PREFIX = "ur5e/"  # the UR5e arm and its Robotiq gripper; scene objects keep their meshes


@dataclass(frozen=True)
class RenderSettings:
    """Renderer quality knobs; the defaults are OGBench's own."""

    shadowsize: int = 4096  # shadow map side in texels
    shadows: bool = True  # whether lights cast shadows
    offsamples: int = 4  # multisampling of the offscreen buffer
    mesh_ratio: float = 1.0  # fraction of faces kept in robot render meshes (1.0 = originals)
    min_faces: int = 1000  # meshes with fewer faces are kept as they are


OGBENCH_DEFAULT = RenderSettings()
FAST = RenderSettings(shadowsize=1024, shadows=False, offsamples=0, mesh_ratio=0.1)
# ``--wm-render`` names (``registry.RENDERS``): fast for the shipped models and their data, ogbench for upstream
# models trained on OGBench's default renders.
RENDERS: dict[str, RenderSettings] = {"fast": FAST, "ogbench": OGBENCH_DEFAULT}


def by_name(name: str) -> RenderSettings:
    """The render settings of a ``--wm-render`` name; ``ValueError`` naming the allowed ones."""
    if name not in RENDERS:
        raise ValueError(f"unknown render {name!r}; allowed: {', '.join(RENDERS)}")
    return RENDERS[name]


def apply_render_settings(model: mjcf.RootElement, settings: RenderSettings) -> None:
    """Write ``settings`` into an uncompiled OGBench MJCF model (in place)."""
    model.visual.quality.shadowsize = settings.shadowsize
    model.visual.quality.offsamples = settings.offsamples
    if not settings.shadows:
        for light in model.find_all("light"):
            light.castshadow = False
    if settings.mesh_ratio < 1.0:
        simplify_robot_meshes(model, settings.mesh_ratio, settings.min_faces)


def compile_mjcf(model: mjcf.RootElement) -> mujoco.MjModel:
    """Compile a dm_control MJCF model the way OGBench does."""
    return mujoco.MjModel.from_xml_string(mjcf_utils.to_string(model), mjcf_utils.get_assets(model))


def simplify_robot_meshes(model: mjcf.RootElement, ratio: float, min_faces: int) -> None:
    """Give the robot's visual (non-colliding) mesh geoms decimated copies of their meshes; pin affected inertials."""
    original = compile_mjcf(model)
    copies: dict[int, Any] = {}
    for geom in model.find_all("geom"):
        mesh = geom.mesh
        if mesh is None or not mesh.full_identifier.startswith(ROBOT_PREFIX):
            continue
        body = geom.parent
        body_id = original.body(body.full_identifier).id
        index = next(i for i, g in enumerate(body.get_children("geom")) if g is geom)
        geom_id = original.body_geomadr[body_id] + index
        mesh_id = original.mesh(mesh.full_identifier).id
        if original.geom_dataid[geom_id] != mesh_id:
            raise RuntimeError(f"MJCF and compiled geom order disagree in body {body.full_identifier}")
        visual = original.geom_contype[geom_id] == 0 and original.geom_conaffinity[geom_id] == 0
        if not visual or original.mesh_facenum[mesh_id] < min_faces:
            continue
        if id(mesh) not in copies:
            attributes = {k: v for k, v in mesh.get_attributes().items() if k not in ("name", "file")}
            data = simplified_obj(mesh.file.contents, mesh.file.extension, ratio)
            # OGBench strips the content hash from asset file names: the prefix must be unique.
            asset = mjcf.Asset(data, ".obj", prefix=mesh.full_identifier.replace("/", "_") + "_render")
            copies[id(mesh)] = mesh.root.asset.add("mesh", name=f"{mesh.name}_render", file=asset, **attributes)
        geom.mesh = copies[id(mesh)]
        if body.inertial is None:  # inertia was computed from the geoms: keep the original values
            body.add(
                "inertial",
                mass=original.body_mass[body_id],
                pos=original.body_ipos[body_id],
                quat=original.body_iquat[body_id],
                diaginertia=original.body_inertia[body_id],
            )


class RenderSettingsMixin:
    """Mixed into an OGBench env class: render settings go in before the first compile, and OGBench
    renders no pixel observations of its own (its step would render stale kinematics; ManipEnv renders)."""

    def __init__(self, *args: Any, render_settings: RenderSettings, **kwargs: Any) -> None:
        self._render_settings = render_settings
        self._render_settings_applied = False
        super().__init__(*args, **kwargs)

    def modify_mjcf_model(self, mjcf_model: mjcf.RootElement) -> mjcf.RootElement:
        """OGBench calls this on every reset, before its lazy first compile; settings go in on the first call."""
        if not self._render_settings_applied:
            apply_render_settings(mjcf_model, self._render_settings)
            self._render_settings_applied = True
        return super().modify_mjcf_model(mjcf_model)  # type: ignore[misc]  # OGBench's env class, next in the MRO

    def get_pixel_observation(self) -> None:
        """Skip OGBench's per-step render; ManipEnv renders once the kinematics are refreshed."""
        return None
