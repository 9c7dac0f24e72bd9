"""The sensing stream: window spacing and clamping, temporal semantics, exposure, determinism."""

from itertools import pairwise

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.stats import binomtest

from pytest_wmrobust import degradations, strategies
from pytest_wmrobust.sensing import SensingStream


def tagged_frames(n, shape=(6, 6, 3)):
    """Frame i is filled with value i (mod 256), so a window's pixels name their records."""
    return np.stack([np.full(shape, i % 256, np.uint8) for i in range(n)])


def proprio(n):
    return np.arange(n, dtype=np.float32)[:, None] * np.ones((1, 4), np.float32)


def stream(name=None, n=40, seed=0, task_id=0, **params):
    cond = None if name is None else degradations.make(name, **params)
    s = SensingStream(cond, seed=seed, task_id=task_id)
    s.prefill(tagged_frames(n), proprio(n))
    return s


def test_clean_window_is_spaced_by_frameskip_and_clamped():
    s = SensingStream(None, seed=0)
    s.push(tagged_frames(1)[0])
    assert s.planning_window().indices == (0, 0, 0)
    s.prefill(tagged_frames(7)[1:])
    w = s.planning_window()
    assert w.indices == (0, 1, 6) and w.clean_indices == (0, 1, 6)
    assert [int(f[0, 0, 0]) for f in w.frames] == [0, 1, 6]
    assert SensingStream(None, seed=0, history=4, frameskip=2).clean_indices(9) == (3, 5, 7, 9)


@pytest.mark.parametrize(
    "name, neutral",
    [
        ("frame_loss", {"p": 0.0}),
        ("substitution_prior", {"p": 0.0}),
        ("substitution_current", {"p": 0.0}),
        ("delay_5", {"steps": 0}),
        ("delay_10", {"steps": 0}),
    ],
)
@given(n=st.integers(1, 80), seed=st.integers(0, 2**32))
def test_neutral_temporal_setting_is_identity(name, neutral, n, seed):
    degraded, clean = stream(name, n=n, seed=seed, **neutral), stream(None, n=n, seed=seed)
    a, b = degraded.planning_window(), clean.planning_window()
    assert a.indices == b.indices and np.array_equal(a.frames, b.frames) and np.array_equal(a.proprio, b.proprio)
    assert not degraded.exposure().exposed


@given(d=st.integers(0, 60), n=st.integers(1, 90))
def test_delay_delivers_exactly_f_t_minus_d_with_its_proprio(d, n):
    s = stream("delay_5", n=n, steps=d)
    w = s.planning_window()
    expected = tuple(max(0, i - d) for i in s.clean_indices())
    assert w.indices == expected
    assert [int(f[0, 0, 0]) for f in w.frames] == [i % 256 for i in expected]
    assert [float(p[0]) for p in w.proprio] == list(map(float, expected))


@given(p=st.floats(0, 1), seed=st.integers(0, 2**32), n=st.integers(1, 120))
def test_frame_loss_never_delivers_a_frame_newer_than_t(p, seed, n):
    cond = degradations.make("frame_loss", p=p)
    episode = cond.episode(seed)
    delivered = [episode.delivered(t) for t in range(n)]
    assert delivered[0] == 0
    assert all(0 <= d <= t for t, d in enumerate(delivered))
    assert all(a <= b for a, b in pairwise(delivered))  # never goes back in time
    assert all(episode.dropped(t) == (delivered[t] != t) for t in range(n))


@pytest.mark.parametrize("p", [0.1, 0.4, 0.8])
def test_frame_loss_drops_at_rate_p(p):
    episode = degradations.make("frame_loss", p=p).episode(12345)
    n = 4000
    drops = sum(episode.dropped(t) for t in range(1, n + 1))
    assert binomtest(drops, n, p).pvalue > 0.001


def test_frame_loss_draws_do_not_depend_on_query_order():
    cond = degradations.make("frame_loss")
    forward = [cond.episode(7).delivered(t) for t in range(600)]
    backward_episode = cond.episode(7)
    backward = [backward_episode.delivered(t) for t in reversed(range(600))][::-1]
    assert forward == backward


@given(n=st.integers(1, 90), seed=st.integers(0, 2**32))
def test_substitutions_touch_only_their_entry(n, seed):
    clean = stream(None, n=n).planning_window()
    prior = stream("substitution_prior", n=n, seed=seed).planning_window()
    current = stream("substitution_current", n=n, seed=seed).planning_window()
    a, b, c = clean.indices
    assert prior.indices == (a, a, c) and current.indices == (a, b, b)
    assert np.array_equal(prior.frames[[0, 2]], clean.frames[[0, 2]]) and np.array_equal(
        prior.frames[1], clean.frames[0]
    )
    assert np.array_equal(current.frames[:2], clean.frames[:2]) and np.array_equal(current.frames[2], clean.frames[1])


def test_substitution_prior_position_must_fit_the_history():
    with pytest.raises(ValueError, match=r"'position'=2 needs 1 <= position <= history - 2.*history is 3"):
        SensingStream(degradations.make("substitution_prior", position=2), seed=0)
    s = SensingStream(degradations.make("substitution_prior", position=2), seed=0, history=5, frameskip=1)
    s.prefill(tagged_frames(10))
    assert s.planning_window().indices == (5, 6, 6, 8, 9)


def test_substitution_probability_is_per_planning_call():
    def hits(seed):
        s = stream("substitution_current", n=60, seed=seed, p=0.5)
        return [s.planning_window().corrupted[-1] for _ in range(400)]

    first = hits(3)
    assert binomtest(sum(first), 400, 0.5).pvalue > 0.001
    assert hits(3) == first and hits(4) != first


def test_exposure_ledger_counts_consumed_windows():
    s = stream("frame_loss", n=31, seed=0)
    for t in range(31, 61):
        if t % 5 == 0:
            s.planning_window()
        s.push(tagged_frames(t + 1)[t], proprio(t + 1)[t])
    e = s.exposure()
    assert e.kind == "dropped" and e.calls == 6 and len(e.windows) == 6
    corrupted = [sum(i != c for i, c in zip(ind, cl, strict=True)) for _, ind, cl in e.windows]
    assert e.entries_corrupted == sum(corrupted) and e.calls_exposed == sum(x > 0 for x in corrupted)
    assert e.calls_latest == sum(ind[-1] != cl[-1] for _, ind, cl in e.windows)
    assert e.to_dict()["calls"] == 6
    s.clean_window()
    assert s.exposure().calls == 6  # the clean counterpart is not a planning call


def test_delay_exposes_every_call_and_the_latest_entry():
    s = stream("delay_10", n=40)
    s.planning_window()
    s.planning_window()
    e = s.exposure()
    assert e.first_call_exposed and e.calls_exposed == 2 and e.calls_latest == 2 and e.latest_exposed


@given(cond=strategies.conditions(), seed=st.integers(0, 2**32), task=st.integers(0, 49))
def test_same_seed_condition_and_task_same_windows(cond, seed, task):
    def run():
        s = SensingStream(cond, seed=seed, task_id=task)
        s.prefill(np.random.default_rng(1).integers(0, 256, (45, 16, 16, 3), dtype=np.uint8))
        return [s.planning_window() for _ in range(3)]

    for a, b in zip(run(), run(), strict=True):
        assert a.indices == b.indices and np.array_equal(a.frames, b.frames)


def test_seed_and_task_change_the_draws():
    def drops(seed, task):
        s = SensingStream(degradations.make("frame_loss"), seed=seed, task_id=task)
        s.prefill(tagged_frames(200))
        return [s._temporal.delivered(t) for t in range(200)]

    assert drops(0, 0) != drops(1, 0) and drops(0, 0) != drops(0, 1) and drops(0, 0) == drops(0, 0)


def test_visual_condition_degrades_window_pixels():
    s = SensingStream(degradations.make("low_light"), seed=0)
    s.prefill(tagged_frames(31))
    w, c = s.planning_window(), s.clean_window()
    assert w.indices == c.indices
    assert np.array_equal(w.frames, np.rint(0.2 * c.frames.astype(float)).astype(np.uint8))


def test_stream_errors_are_clear():
    with pytest.raises(ValueError, match="condition must be a Condition"):
        SensingStream("low_light", seed=0)
    with pytest.raises(ValueError, match="history must be an integer >= 1"):
        SensingStream(None, seed=0, history=0)
    with pytest.raises(RuntimeError, match="stream is empty"):
        SensingStream(None, seed=0).planning_window()
    s = SensingStream(None, seed=0)
    s.push(tagged_frames(1)[0])
    with pytest.raises(ValueError, match="differs from the episode's frame shape"):
        s.push(np.zeros((7, 6, 3), np.uint8))
    with pytest.raises(ValueError, match="push proprio at every step or at none"):
        s.push(tagged_frames(1)[0], np.zeros(4))


DIGEST = """
import hashlib, numpy as np
from pytest_wmrobust import degradations
from pytest_wmrobust.sensing import SensingStream
h = hashlib.sha256()
for name in degradations.CONDITIONS:
    s = SensingStream(degradations.make(name), seed=11, task_id="scene-drawer-007")
    s.prefill(np.random.default_rng(2).integers(0, 256, (60, 32, 32, 3), dtype=np.uint8))
    for _ in range(3):
        w = s.planning_window()
        h.update(w.frames.tobytes()); h.update(repr(w.indices).encode())
print(h.hexdigest())
"""


def test_same_windows_in_another_process():
    """Seeds come from a stable hash, so a fresh interpreter (an xdist worker) draws the same frames."""
    import subprocess
    import sys

    runs = {
        subprocess.run(
            [sys.executable, "-c", DIGEST],
            capture_output=True,
            text=True,
            check=True,
            env={"PYTHONHASHSEED": str(seed), "PATH": "/usr/bin:/bin"},
        ).stdout
        for seed in (1, 2)
    }
    assert len(runs) == 1 and len(runs.pop().strip()) == 64


def test_first_window_is_clean_with_probability_one_minus_p():
    """Occlusion is timed from the start state: of the first window [t-10, t-5, t] only t can be occluded."""
    from scipy.stats import binom

    cond, n = degradations.make("transient_occlusion"), 400  # p = 0.8
    clean = 0
    for task in range(n):
        s = SensingStream(cond, seed=0, task_id=task)
        s.prefill(tagged_frames(31))
        w, c = s.planning_window(), s.clean_window()
        assert np.array_equal(w.frames[:2], c.frames[:2])  # pre-roll entries are untouched
        clean += bool(np.array_equal(w.frames, c.frames))
    low, high = binom.ppf([0.0005, 0.9995], n, 0.2)
    assert low <= clean <= high, f"{clean}/{n} first windows clean; expected about {0.2 * n:.0f}"


def test_bad_stream_inputs_are_clear():
    with pytest.raises(ValueError, match=r"task_id must be an int or a str.*3\.5"):
        SensingStream(None, seed=0, task_id=3.5)
    s = SensingStream(None, seed=0)
    with pytest.raises(ValueError, match="prefill: 5 frames but 4 proprioception rows"):
        s.prefill(tagged_frames(5), proprio(4))


def test_a_composed_condition_is_its_visual_part_on_its_temporal_parts_records():
    from pytest_wmrobust import degradations

    both = degradations.make("low_light+delay_5", **{"low_light.gain": 0.5, "delay_5.steps": 10})
    assert both.to_dict() == {
        "name": "low_light+delay_5",
        "family": "composed",
        "params": {"low_light.gain": 0.5, "delay_5.steps": 10},
    }
    assert (both.visual, both.temporal) == (
        degradations.make("low_light", gain=0.5),
        degradations.make("delay_5", steps=10),
    )
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 256, (30, 8, 8, 3), dtype=np.uint8)
    streams = {}
    for cond in (both, both.visual, both.temporal):
        s = SensingStream(cond, seed=0, history=3, frameskip=5)
        s.prefill(frames)
        streams[cond.name] = s.planning_window()
    composed, dark, late = streams["low_light+delay_5"], streams["low_light"], streams["delay_5"]
    assert composed.indices == late.indices != dark.indices  # which records: the temporal part's
    visual = both.visual.episode(0, frames[0].shape)
    assert np.array_equal(composed.frames, np.stack([visual.apply(frames[i], i - 29) for i in late.indices]))


def test_a_composed_condition_is_one_visual_then_one_temporal():
    from pytest_wmrobust import degradations

    with pytest.raises(ValueError, match=r"one visual and one temporal condition, visual first \(delay_5 is temporal"):
        degradations.make("delay_5+low_light")
    with pytest.raises(ValueError, match=r"compose exactly two"):
        degradations.make("low_light+delay_5+frame_loss")
    with pytest.raises(
        ValueError, match=r"low_light\+delay_5: unknown parameter\(s\) 'gain'; allowed: low_light.gain, delay_5.steps"
    ):
        degradations.make("low_light+delay_5", gain=0.5)  # parameters are named by part
