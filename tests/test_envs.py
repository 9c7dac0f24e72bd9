"""The OGBench envs: real rendering against stored references, exact restore, success, oracles, fast-render physics."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import pytest_wmrobust.envs as envs
from pytest_wmrobust.envs import gl_backend
from pytest_wmrobust.envs.meshes import decimate, read_mesh, simplified_obj
from pytest_wmrobust.envs.scene_drawer import DRAWER_CLOSED, DRAWER_OPEN

DATA = Path(__file__).parent / "data"
REF_SIZE = 112  # references are stored area-downsampled: small files, tolerant of tiny rasteriser changes
ACTIONS = np.array([[0.6, -0.4, 0.2, 0.3, 1.0], [0.6, -0.4, -0.3, 0.3, -1.0], [-0.2, 0.5, 0.0, -0.5, 0.5]])


@pytest.fixture(scope="module", params=envs.ENV_NAMES)
def env(request: pytest.FixtureRequest) -> Iterator[envs.ManipEnv]:
    made = envs.make(request.param)
    yield made
    made.close()


def _reference_path(name: str) -> Path:
    return DATA / f"env_{name.replace('-', '_')}_frame.png"


def test_unknown_env_name_lists_the_allowed_ones() -> None:
    with pytest.raises(ValueError, match=r"'no-such-env'.*scene-drawer, cube"):
        envs.make("no-such-env")


@pytest.mark.slow  # builds and renders the env
def test_interface(env: envs.ManipEnv) -> None:
    frame = env.reset(0)
    assert frame.shape == env.frame_shape == (224, 224, 3) and frame.dtype == np.uint8
    assert env.action_dim == 5
    proprio = env.proprio()
    assert proprio.shape == (env.proprio_dim,) and proprio.dtype == np.float32
    assert np.isclose(proprio[3] ** 2 + proprio[4] ** 2, 1.0) and 0.0 <= proprio[5] <= 1.0
    assert env.object_position().shape == ((1,) if env.name == "scene-drawer" else (3,))


@pytest.mark.slow  # builds and renders the env
@pytest.mark.parametrize("bad", [np.zeros(4), np.zeros((1, 5)), np.full(5, np.nan)])
def test_bad_action_is_a_clear_error(env: envs.ManipEnv, bad: np.ndarray) -> None:
    env.reset(0)
    with pytest.raises(ValueError, match="action"):
        env.step(bad)


@pytest.mark.slow  # builds and renders the env
def test_frame_matches_stored_reference(env: envs.ManipEnv) -> None:
    import cv2

    env.reset(0)
    for action in ACTIONS:
        frame = env.step(action)
    small = cv2.resize(frame, (REF_SIZE, REF_SIZE), interpolation=cv2.INTER_AREA)
    path = _reference_path(env.name)
    if os.environ.get("WMROBUST_REGEN_ENV_REFS"):
        cv2.imwrite(str(path), small[:, :, ::-1])
        pytest.skip(f"wrote {path}")
    reference = cv2.imread(str(path))[:, :, ::-1]
    assert np.abs(small.astype(int) - reference).mean() < 1.0


@pytest.mark.slow  # builds and renders the env
def test_reset_is_seeded_and_leaves_global_rng_alone(env: envs.ManipEnv) -> None:
    before = np.random.get_state()[1].copy()
    env.reset(3)
    first = env.get_state()
    env.reset(4)
    assert env.get_state() != first
    env.reset(3)
    assert env.get_state() == first
    env.oracle(noise_std=0.1, rng=0).act()
    assert np.array_equal(np.random.get_state()[1], before)


@pytest.mark.slow  # builds and renders the env
def test_restore_and_render_is_identical_every_time(env: envs.ManipEnv) -> None:
    env.reset(1)
    live = [env.step(a) for a in ACTIONS]
    state = env.get_state()
    qpos = state.qpos.copy()
    qpos[:6] += 0.05  # the arm joints
    other = replace(state, qpos=qpos)
    frames = [env.reset_to(state), env.render(), env.reset_to(other), env.reset_to(state)]
    for frame in [frames[0], frames[1], frames[3]]:
        assert np.array_equal(frame, live[-1])
    assert not np.array_equal(frames[2], live[-1])


@pytest.mark.slow  # builds and renders the env
def test_restored_state_continues_bit_identically(env: envs.ManipEnv) -> None:
    env.reset(2)
    rng = np.random.default_rng(0)
    for action in rng.uniform(-1, 1, (5, 5)):
        env.step(action)
    state = env.get_state()
    actions = rng.uniform(-1, 1, (15, 5))
    live = [env.step(a) for a in actions]
    live_end = env.get_state()
    env.reset_to(state)
    replayed = [env.step(a) for a in actions]
    assert env.get_state() == live_end
    assert all(np.array_equal(a, b) for a, b in zip(live, replayed, strict=True))


@pytest.mark.slow  # builds and renders the env
def test_success_and_terminal_error(env: envs.ManipEnv) -> None:
    env.reset(0)
    state = env.get_state()
    obj = env._object_slice()
    here = env.object_position(state)
    offset = np.zeros_like(here)
    offset[0] = 0.03 if here[0] < -0.08 or env.name == "cube" else -0.03  # stay inside the drawer's range

    def moved(delta: float) -> envs.EnvState:
        qpos = state.qpos.copy()
        qpos[obj] = here + offset / 0.03 * delta
        return replace(state, qpos=qpos)

    env.reset_to(state)
    assert env.success(moved(0.03)) and env.terminal_error_mm(moved(0.03)) == pytest.approx(30.0)
    assert not env.success(moved(0.06)) and env.terminal_error_mm(moved(0.06)) == pytest.approx(60.0)
    assert env.success(moved(0.06), tol=0.07)
    env.reset_to(moved(0.06))  # the state itself now sits 60 mm from the original
    assert not env.success(state) and env.terminal_error_mm(state) == pytest.approx(60.0)
    assert env.success(moved(0.06)) and env.terminal_error_mm(moved(0.06)) == 0.0


def _run_oracle(env: envs.ManipEnv, rng: int, kind: str = "markov") -> int:
    driver = env.oracle(noise_std=0.05, rng=rng, kind=kind)
    steps = 0
    while not driver.done and steps < 250:
        env.step(driver.act())
        steps += 1
    return steps


@pytest.mark.slow  # builds and renders the env
@pytest.mark.parametrize("kind", ["markov", "plan"])
def test_oracle_opens_and_closes_the_drawer(kind: str) -> None:
    env = envs.make("scene-drawer", seed=5)
    for _ in range(2):  # toward the sampled target, then back
        target = float(env.target()[0])
        assert abs(env.object_position()[0] - target) > 0.12
        assert _run_oracle(env, rng=1, kind=kind) < 250
        assert abs(env.object_position()[0] - target) <= 0.04
        env.set_target(np.array([DRAWER_CLOSED if target == DRAWER_OPEN else DRAWER_OPEN]))
    env.close()


@pytest.mark.slow  # builds and renders the env
def test_oracle_moves_the_cube_to_its_target() -> None:
    env = envs.make("cube", seed=2)
    target = env.target()
    assert np.linalg.norm(env.object_position() - target) > 0.1
    assert _run_oracle(env, rng=0) < 250
    assert np.linalg.norm(env.object_position() - target) <= 0.04
    env.close()


@pytest.mark.slow  # builds and renders the env
def test_physics_identical_with_simplified_meshes() -> None:
    fast = envs.make("scene-drawer", envs.FAST, seed=4)
    full = envs.make("scene-drawer", replace(envs.FAST, mesh_ratio=1.0), seed=4)
    assert fast.get_state() == full.get_state()
    for action in np.random.default_rng(0).uniform(-1, 1, (30, 5)):
        fast.step(action)
        full.step(action)
    assert np.array_equal(fast.get_state().qpos, full.get_state().qpos)
    assert fast.get_state() == full.get_state()
    fast.close()
    full.close()


@pytest.mark.slow  # builds and renders the env
def test_state_arrays_round_trip(env: envs.ManipEnv, tmp_path: Path) -> None:
    env.reset(0)
    a = env.get_state()
    env.step(ACTIONS[0])
    b = env.get_state()
    np.savez(tmp_path / "s.npz", **a.to_arrays("start_"), **envs.EnvState.stack([a, b], "many_"))
    with np.load(tmp_path / "s.npz") as npz:
        assert envs.EnvState.from_arrays(npz, "start_") == a
        assert envs.EnvState.unstack(npz, "many_") == [a, b]
    with pytest.raises(ValueError, match=r"state\.qpos"):
        env.reset_to(replace(a, qpos=a.qpos[:-1]))


def _sphere(n: int = 60) -> tuple[np.ndarray, np.ndarray]:
    theta, phi = np.meshgrid(np.linspace(0, np.pi, n), np.linspace(0, 2 * np.pi, n, endpoint=False), indexing="ij")
    v = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n), indexing="ij")
    a, b, c, d = i * n + j, i * n + (j + 1) % n, (i + 1) * n + j, (i + 1) * n + (j + 1) % n
    return v, np.concatenate([np.stack([a, c, b], -1), np.stack([b, c, d], -1)]).reshape(-1, 3)


def test_decimator_and_mesh_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    vertices, faces = _sphere()
    small_v, small_f = decimate(vertices, faces, 0.1)
    assert 0.05 * len(faces) <= len(small_f) <= 0.1 * len(faces)
    assert all(np.all(small_f[:, i] != small_f[:, (i + 1) % 3]) for i in range(3))  # no degenerate faces
    assert np.abs(np.linalg.norm(small_v, axis=1) - 1).max() < 0.1  # still the unit sphere
    monkeypatch.setenv("WMROBUST_CACHE", str(tmp_path))
    obj = "".join(f"v {x} {y} {z}\n" for x, y, z in vertices) + "".join(
        f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in faces
    )
    first = simplified_obj(obj.encode(), ".obj", 0.1)
    assert len(list((tmp_path / "meshes").glob("*.obj"))) == 1
    assert simplified_obj(obj.encode(), ".obj", 0.1) == first
    assert len(read_mesh(first, ".obj")[1]) == len(small_f)


def test_no_gl_backend_is_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    def missing(lib: str) -> object:
        def probe() -> None:
            raise OSError(f"{lib}: cannot open shared object file: No such file or directory")

        return probe

    monkeypatch.setattr(gl_backend, "PROBES", {"egl": missing("libEGL.so.1"), "osmesa": missing("libOSMesa.so.8")})
    monkeypatch.setattr(gl_backend, "_choice", None)
    monkeypatch.setattr(gl_backend, "_context_ok", False)
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.delitem(sys.modules, "mujoco")  # as if nothing had imported it yet
    with pytest.raises(envs.RenderBackendError) as err:
        envs.make("cube")
    message = str(err.value)
    for expected in [
        "MUJOCO_GL=egl",
        "MUJOCO_GL=osmesa",
        "libEGL.so.1: cannot open",
        "libOSMesa.so.8",
        "libegl1 libegl-mesa0 libgl1-mesa-dri",
        "libosmesa6",
    ]:
        assert expected in message


def test_backend_falls_back_to_osmesa(monkeypatch: pytest.MonkeyPatch) -> None:
    def no_egl() -> None:
        raise OSError("EGL found no device")

    monkeypatch.setattr(gl_backend, "PROBES", {"egl": no_egl, "osmesa": lambda: None})
    monkeypatch.setattr(gl_backend, "_choice", None)
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.delitem(sys.modules, "mujoco")
    choice = gl_backend.select_backend()
    assert choice.backend == "osmesa" and os.environ["MUJOCO_GL"] == "osmesa"
    assert choice.failures == (("egl", "EGL found no device"),)
