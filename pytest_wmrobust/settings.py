"""The run's resolved settings, stored on the pytest config for fixtures and hooks to read."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from . import options


@dataclass(frozen=True)
class RunSettings:
    """What the user asked for; ``None`` fields fall back to the defaults documented on each option."""

    wm: str  # the primary model (the first of ``models``)
    suite: str | None
    seed: int
    env: str = "scene-drawer"
    tasks: int | tuple[int, ...] | None = None  # the first N tasks, or these task numbers
    conditions: tuple[str, ...] = ()
    profile: str = "paper"
    planner: str = "cem"  # --wm-planner: cem or a user's package.module:factory
    render: str = "fast"  # --wm-render: the envs.RENDERS settings every frame of the run is rendered with
    precision: str = "auto"  # --wm-precision as asked; each session resolves it for its model (``precision``)
    checkpoint: str | None = None
    device: str = "cpu"
    threads: int = 1
    fuzz_profile: str = "quick"
    frontier_steps: int = 5
    calibrate_margin: float = 2.0  # --suite=calibrate: suggested thresholds this factor beyond the noise floor
    episodes: Path | None = None  # --wm-episodes: recorded episodes instead of the simulator's tasks
    episode_stride: int = 10
    goal_offset: int = 20
    report: Path | None = None
    cache: Path | None = None
    compare: Path | None = None
    compare_fail: str | None = None
    compare_force: bool = False
    allow_drift: bool = False  # run although the start frames no longer render to the task set's digests
    models: tuple[str, ...] = ()  # every model of the run, in --wm order (just ``wm`` unless several are named)

    def __post_init__(self) -> None:
        if not self.models:
            object.__setattr__(self, "models", (self.wm,))

    @property
    def cache_dir(self) -> Path:
        """The run cache's folder: always set in an active run (``from_config``), needed by every session."""
        if self.cache is None:
            raise ValueError("these run settings name no cache folder (RunSettings(cache=...); from_config sets it)")
        return self.cache

    @classmethod
    def from_config(cls, config: pytest.Config) -> RunSettings | None:
        """The settings of an active run, ``None`` when ``--wm`` (or its ini twin) is not set."""
        by_dest = {opt.dest: opt for opt in options.OPTIONS}
        if not options.active(config):
            suite = options.raw(config, by_dest["suite"])[0]
            if suite is not None:
                raise pytest.UsageError(f"--suite={suite} needs --wm to name the world model under test")
            return None
        v = options.resolve(config)
        here = Path(config.invocation_params.dir)  # like --junitxml, paths are relative to where pytest runs
        models = tuple(v["wm"].split(","))
        if len(models) > 1 and v["wm_checkpoint"] is not None:
            raise pytest.UsageError(
                f"--wm-checkpoint names one model's weights; run --wm={v['wm']} without it, or one model at a time"
            )
        env = v["wm_env"] or ("cube" if v["suite"] == "cube" else "scene-drawer")
        return cls(
            wm=models[0],
            models=models,
            suite=v["suite"],
            seed=v["wm_seed"],
            env=env,
            tasks=v["wm_tasks"],
            conditions=v["wm_conditions"] or (),
            profile=v["wm_profile"],
            planner=v["wm_planner"],
            render=v["wm_render"],
            precision=v["wm_precision"],
            checkpoint=v["wm_checkpoint"],
            device=v["wm_device"],
            threads=v["wm_threads"],
            fuzz_profile=v["wm_fuzz_profile"],
            frontier_steps=v["wm_frontier_steps"],
            calibrate_margin=v["wm_calibrate_margin"],
            episodes=None if v["wm_episodes"] is None else here / v["wm_episodes"],
            episode_stride=v["wm_episode_stride"],
            goal_offset=v["wm_goal_offset"],
            report=None if v["wm_report"] is None else here / v["wm_report"],
            cache=here / v["wm_cache"] if v["wm_cache"] else Path(config.rootpath) / ".wmrobust-cache",
            compare=None if v["wm_compare"] is None else here / v["wm_compare"],
            compare_fail=v["wm_compare_fail"],
            compare_force=bool(v["wm_compare_force"]),
            allow_drift=bool(v["wm_allow_drift"]),
        )


SETTINGS = pytest.StashKey[RunSettings]()
