"""Training data: oracle trajectories with action noise, one compressed file per episode.

    python -m pytest_wmrobust.data collect --env scene-drawer --episodes 400 --out data/scene-drawer

Each episode file (``episode_00012.npz``) holds frames at the models' input size
(rendered at 224 px by the same camera and settings as the suites, then
area-resized), actions, proprioception and task-object positions. Files are
written atomically and listed with their sha256 in ``manifest.json``; a rerun
skips verified episodes (resumable), and loading verifies every file, so a
corrupted or truncated episode is a clear :class:`DataError`, never silent.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import os
import time
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .atomic import write_bytes_atomic, write_text_atomic
from .progress import Progress
from .registry import ENVS
from .seeding import stable_seed

if TYPE_CHECKING:  # the envs import mujoco
    from .envs.manip_env import ManipEnv

FORMAT_VERSION = 1
IMAGE_SIZE = 64  # the default input size: the shipped models'
FIELDS = ("frames", "actions", "proprio", "object")
SETTING_DEFAULTS = {"hold": 0}  # collection settings added after datasets were made without them


class DataError(ValueError):
    """A dataset file is missing, corrupted, truncated or of another format."""


@dataclass(frozen=True)
class Episode:
    """One trajectory: frames (T+1, s, s, 3) uint8, actions (T, 5), proprio (T+1, P), object (T+1, k)."""

    frames: np.ndarray
    actions: np.ndarray
    proprio: np.ndarray
    object: np.ndarray

    def __len__(self) -> int:
        return len(self.actions)


def encode_episode(ep: Episode) -> bytes:
    """The compressed npz bytes of an episode (with the format version)."""
    buf = io.BytesIO()
    np.savez_compressed(buf, format_version=np.int64(FORMAT_VERSION), **{k: getattr(ep, k) for k in FIELDS})
    return buf.getvalue()


def read_episode(path: Path, sha256: str | None = None) -> Episode:
    """Load and check one episode file; ``DataError`` names the file and what is wrong."""
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise DataError(f"{path}: cannot read episode file ({err})") from None
    if sha256 is not None and hashlib.sha256(raw).hexdigest() != sha256:
        raise DataError(
            f"{path}: sha256 differs from manifest.json (corrupted or replaced); delete it and rerun collect"
        )
    try:
        with np.load(io.BytesIO(raw)) as npz:
            arrays = {k: npz[k] for k in (*FIELDS, "format_version")}
    except (zipfile.BadZipFile, ValueError, KeyError, OSError, EOFError) as err:
        raise DataError(f"{path}: corrupted or truncated episode file ({type(err).__name__}: {err})") from None
    if int(arrays["format_version"]) != FORMAT_VERSION:
        raise DataError(f"{path}: format version {int(arrays['format_version'])}, this package reads {FORMAT_VERSION}")
    ep = Episode(**{k: arrays[k] for k in FIELDS})
    t = len(ep.actions)
    if not (len(ep.frames) == len(ep.proprio) == len(ep.object) == t + 1) or ep.frames.dtype != np.uint8:
        raise DataError(
            f"{path}: inconsistent lengths or dtypes (frames {ep.frames.shape} {ep.frames.dtype}, "
            f"actions {ep.actions.shape}, proprio {ep.proprio.shape})"
        )
    return ep


class Dataset:
    """A collected dataset folder: its manifest and verified episodes."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        manifest = self.root / "manifest.json"
        if not manifest.exists():
            raise DataError(f"{self.root}: no manifest.json; collect with 'python -m pytest_wmrobust.data collect'")
        try:
            self.manifest = json.loads(manifest.read_text())
        except json.JSONDecodeError as err:
            raise DataError(f"{manifest}: not valid JSON ({err})") from None
        if self.manifest.get("format_version") != FORMAT_VERSION:
            raise DataError(
                f"{manifest}: format version {self.manifest.get('format_version')}, expected {FORMAT_VERSION}"
            )
        self.env = self.manifest["env"]

    @property
    def names(self) -> list[str]:
        return sorted(self.manifest["episodes"])

    def load(self, names: list[str] | None = None) -> list[Episode]:
        """Every episode (or those named), each verified against its manifest digest."""
        files = self.manifest["episodes"]
        return [read_episode(self.root / n, files[n]["sha256"]) for n in (names or self.names)]

    def split(self, val_fraction: float = 0.1) -> tuple[list[str], list[str]]:
        """A fixed train/validation split of episode names (every k-th episode validates)."""
        names = self.names
        k = max(2, round(1 / val_fraction))
        return [n for i, n in enumerate(names) if i % k], [n for i, n in enumerate(names) if not i % k]


def run_motion(env: ManipEnv, rng: np.random.Generator, noise: float, max_steps: int) -> Iterator[np.ndarray]:
    """Yield the noisy oracle's actions for one motion toward the env's current target (caller steps the env)."""
    driver = env.oracle(noise_std=noise, rng=rng)
    for _ in range(max_steps):
        if driver.done:
            return
        yield driver.act()


def oracle_actions(
    env: ManipEnv, rng: np.random.Generator, noise: float, max_steps: int, hold: int = 0
) -> Iterator[np.ndarray]:
    """Two oracle motions from the env's current episode (drawer: there and back; cube: two moves), each followed
    by 0..``hold`` steps of holding still (no motion, the gripper as it was): what a planner whose horizon outlasts
    the motion must predict, and the oracle data alone never shows.

    The caller steps the env with each yielded action; ``max_steps`` bounds both motions together.
    """
    for motion in range(2):
        if motion:
            env.set_target(next_target(env, rng))
        last = None
        for last in run_motion(env, rng, noise, max_steps // 2):
            yield last
        if hold:
            still = np.zeros(5, np.float32)
            still[4] = 0.0 if last is None else last[4]
            for _ in range(int(rng.integers(0, hold + 1))):
                yield still.copy()


def next_target(env: ManipEnv, rng: np.random.Generator) -> np.ndarray:
    """The second motion's target: the drawer's other end, or a fresh uniform cube target."""
    if env.name == "scene-drawer":
        from .envs.scene_drawer import DRAWER_CLOSED, DRAWER_OPEN

        return np.array(
            [DRAWER_CLOSED if float(env.object_position()[0]) < (DRAWER_OPEN + DRAWER_CLOSED) / 2 else DRAWER_OPEN]
        )
    low, high = env.ogbench_env._target_sampling_bounds
    xy = rng.uniform(low, high)
    return np.array([xy[0], xy[1], env.object_position()[2]])


def _collect_one(args: tuple[str, int, int, float, int, int, int]) -> tuple[str, bytes, int, float]:
    """Worker: one episode of two oracle motions (drawer: open then close or the reverse; cube: two moves)."""
    import cv2

    env_name, seed, index, noise, max_steps, size, hold = args
    start = time.perf_counter()
    env = _worker_env(env_name)
    rng = np.random.default_rng(stable_seed(seed, env_name, index))
    frame = env.reset(int(rng.integers(2**31)))
    frames, actions, proprio, objects = [], [], [], []

    def record(frame: np.ndarray) -> None:
        frames.append(cv2.resize(frame, (size, size), interpolation=cv2.INTER_AREA))
        proprio.append(env.proprio())
        objects.append(env.object_position())

    record(frame)
    for action in oracle_actions(env, rng, noise, max_steps, hold):
        record(env.step(action))
        actions.append(action)
    ep = Episode(
        np.stack(frames),
        np.asarray(actions, np.float32),
        np.asarray(proprio, np.float32),
        np.asarray(objects, np.float32),
    )
    return f"episode_{index:05d}.npz", encode_episode(ep), len(frames), time.perf_counter() - start


_ENV: dict[str, ManipEnv] = {}  # one environment per worker process, reused across its episodes


def _worker_env(name: str) -> ManipEnv:
    if name not in _ENV:
        from . import envs

        _ENV[name] = envs.make(name)
    return _ENV[name]


def collect(
    env: str,
    episodes: int,
    out: Path,
    seed: int = 0,
    noise: float = 0.1,
    workers: int | None = None,
    max_steps: int = 300,
    image_size: int = IMAGE_SIZE,
    hold: int = 0,
) -> Path:
    """Collect ``episodes`` noisy oracle episodes into ``out`` (resumable; parallel over processes)."""
    import multiprocessing as mp

    out.mkdir(parents=True, exist_ok=True)
    manifest_path = out / "manifest.json"
    if not 16 <= image_size <= 224:
        raise ValueError(f"image size {image_size!r}: allowed 16..224 (frames are rendered at 224 px, then resized)")
    settings = {
        "env": env,
        "seed": seed,
        "noise": noise,
        "max_steps": max_steps,
        "image_size": image_size,
        "hold": hold,
    }
    manifest: dict[str, Any] = {"format_version": FORMAT_VERSION, **settings, "episodes": {}}
    if manifest_path.exists():
        old = json.loads(manifest_path.read_text())
        before = {k: old.get(k, SETTING_DEFAULTS.get(k)) for k in settings}
        if before != settings:
            raise DataError(f"{out}: collected with other settings {before}; use another folder")
        manifest = old
    done = {
        n
        for n, meta in manifest["episodes"].items()
        if (out / n).exists() and hashlib.sha256((out / n).read_bytes()).hexdigest() == meta["sha256"]
    }
    manifest["episodes"] = {n: manifest["episodes"][n] for n in done}
    todo = [i for i in range(episodes) if f"episode_{i:05d}.npz" not in done]
    workers = workers or os.cpu_count() or 1
    per_episode = {"scene-drawer": 80, "cube": 250}.get(env, 150)  # frames, measured with the default settings
    frames_per_second = 45.0 * workers  # one process renders and steps ~45 frames/s on this project's machines
    print(
        f"collect {env}: {len(todo)} episodes to go ({len(done)} already verified), {workers} processes; estimate "
        f"~{len(todo) * per_episode} frames, ~{len(todo) * per_episode * 2e3 * (image_size / 64) ** 2 / 1e6:.0f} MB, "
        f"~{len(todo) * per_episode / frames_per_second / 60:.0f} min",
        flush=True,
    )
    frames_total = sum(m["frames"] for m in manifest["episodes"].values())
    start = time.perf_counter()
    ctx = mp.get_context("spawn")
    with Progress(episodes, "episodes", f"collect {env}", done=len(done)) as bar, ctx.Pool(workers) as pool:
        jobs = [(env, seed, i, noise, max_steps, image_size, hold) for i in todo]
        fresh = 0
        for name, data, frames, _ in pool.imap_unordered(_collect_one, jobs):
            write_bytes_atomic(out / name, data)
            manifest["episodes"][name] = {"sha256": hashlib.sha256(data).hexdigest(), "frames": frames}
            write_text_atomic(manifest_path, json.dumps(manifest, indent=1, sort_keys=True))
            frames_total += frames
            fresh += frames
            fps = fresh / (time.perf_counter() - start)
            bar.update(1, extra=f"{frames_total} frames, {fps:.1f} frames/s")
    size = sum((out / n).stat().st_size for n in manifest["episodes"])
    print(f"collect {env}: {len(manifest['episodes'])} episodes, {frames_total} frames, {size / 1e6:.0f} MB in {out}")
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m pytest_wmrobust.data", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    c = sub.add_parser("collect", help="collect noisy oracle episodes")
    c.add_argument("--env", required=True, choices=ENVS)
    c.add_argument("--episodes", type=int, required=True)
    c.add_argument("--out", type=Path, required=True)
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--noise", type=float, default=0.1, help="Gaussian action noise std (OGBench's data uses noise)")
    c.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    c.add_argument("--max-steps", type=int, default=300)
    c.add_argument("--image-size", type=int, default=IMAGE_SIZE, help=f"frame size stored (default {IMAGE_SIZE})")
    c.add_argument("--hold", type=int, default=0, help="after each motion hold still for 0..N steps (default 0)")
    v = sub.add_parser("verify", help="check every episode of a dataset against its manifest")
    v.add_argument("root", type=Path)
    args = parser.parse_args(argv)
    if args.command == "collect":
        collect(
            args.env,
            args.episodes,
            args.out,
            args.seed,
            args.noise,
            args.workers,
            args.max_steps,
            args.image_size,
            args.hold,
        )
    else:
        ds = Dataset(args.root)
        eps = ds.load()
        print(f"{args.root}: {len(eps)} episodes, {sum(len(e) + 1 for e in eps)} frames, all verified")


if __name__ == "__main__":
    main()
