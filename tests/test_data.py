"""Training-data files: round trip, manifest verification, corruption and truncation are clear errors."""

import json

import numpy as np
import pytest

from pytest_wmrobust.data import DataError, Dataset, Episode, collect, encode_episode, read_episode
from pytest_wmrobust.training import Windows, normalisation


def episode(t=30, seed=0):
    rng = np.random.default_rng(seed)
    return Episode(
        rng.integers(0, 256, (t + 1, 64, 64, 3), dtype=np.uint8),
        rng.normal(size=(t, 5)).astype(np.float32),
        rng.normal(size=(t + 1, 6)).astype(np.float32),
        rng.normal(size=(t + 1, 1)).astype(np.float32),
    )


def test_round_trip(tmp_path):
    ep = episode()
    path = tmp_path / "e.npz"
    path.write_bytes(encode_episode(ep))
    back = read_episode(path)
    assert all(np.array_equal(getattr(ep, k), getattr(back, k)) for k in ("frames", "actions", "proprio", "object"))


def test_truncated_and_corrupted_files_are_clear_errors(tmp_path):
    data = encode_episode(episode())
    path = tmp_path / "e.npz"
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(DataError, match=r"e\.npz: corrupted or truncated episode file"):
        read_episode(path)
    flipped = bytearray(data)
    flipped[len(data) // 3] ^= 0xFF
    path.write_bytes(bytes(flipped))
    with pytest.raises(DataError, match=r"e\.npz"):
        read_episode(path)
    path.write_bytes(data)
    with pytest.raises(DataError, match=r"sha256 differs from manifest\.json"):
        read_episode(path, sha256="0" * 64)


def test_dataset_needs_a_manifest(tmp_path):
    with pytest.raises(DataError, match=r"no manifest\.json"):
        Dataset(tmp_path)
    (tmp_path / "manifest.json").write_text("{not json")
    with pytest.raises(DataError, match="not valid JSON"):
        Dataset(tmp_path)


def test_windows_and_normalisation():
    eps = [episode(30, 0), episode(40, 1)]
    windows = Windows(eps, frames_per_window=4, frameskip=5)
    assert len(windows) == (30 - 15 + 1) + (40 - 15 + 1)
    _, frames, proprio, actions = windows.gather([(1, 2)])
    assert frames.shape == (1, 4, 64, 64, 3) and proprio.shape == (1, 4, 6) and actions.shape == (1, 3, 25)
    assert np.array_equal(frames[0, 1], eps[1].frames[7]) and np.array_equal(
        actions[0, 2], eps[1].actions[12:17].reshape(-1)
    )
    norms = normalisation(eps)
    assert norms["action_mean"].shape == (25,) and np.allclose(norms["action_mean"][:5], norms["action_mean"][5:10])


@pytest.mark.slow
def test_collect_is_resumable_and_verified(tmp_path):
    """Real oracle episodes through the real renderer: two episodes, then a rerun that skips them."""
    out = tmp_path / "d"
    collect("scene-drawer", 2, out, seed=0, noise=0.1, workers=1, max_steps=60)
    manifest = json.loads((out / "manifest.json").read_text())
    assert sorted(manifest["episodes"]) == ["episode_00000.npz", "episode_00001.npz"]
    eps = Dataset(out).load()
    assert all(e.frames.shape[1:] == (64, 64, 3) and len(e) > 10 for e in eps)
    before = (out / "episode_00000.npz").stat().st_mtime_ns
    (out / "episode_00001.npz").write_bytes(b"garbage")  # a damaged episode is collected again
    collect("scene-drawer", 2, out, seed=0, noise=0.1, workers=1, max_steps=60)
    assert (out / "episode_00000.npz").stat().st_mtime_ns == before
    assert len(Dataset(out).load()) == 2
    with pytest.raises(DataError, match="collected with other settings"):
        collect("scene-drawer", 2, out, seed=1, noise=0.1, workers=1, max_steps=60)
    with pytest.raises(DataError, match="collected with other settings"):  # another frame size is another dataset
        collect("scene-drawer", 2, out, seed=0, noise=0.1, workers=1, max_steps=60, image_size=128)


@pytest.mark.slow
def test_collect_stores_the_frame_size_and_holds_asked_for(tmp_path):
    collect("scene-drawer", 2, tmp_path / "d", seed=0, noise=0.1, workers=1, max_steps=40, image_size=128, hold=8)
    episodes = Dataset(tmp_path / "d").load()
    assert episodes[0].frames.shape[1:] == (128, 128, 3)
    manifest = json.loads((tmp_path / "d" / "manifest.json").read_text())
    assert (manifest["image_size"], manifest["hold"]) == (128, 8)
    still = [a for ep in episodes for a in ep.actions if not a[:4].any()]  # held: no motion at all
    assert still  # noisy oracle actions are never exactly still: these are the holds
    plain = collect("scene-drawer", 2, tmp_path / "p", seed=0, noise=0.1, workers=1, max_steps=40, image_size=128)
    assert not [a for ep in Dataset(plain).load() for a in ep.actions if not a[:4].any()]


def test_a_frame_size_outside_the_render_is_refused(tmp_path):
    with pytest.raises(ValueError, match=r"image size 300: allowed 16\.\.224"):
        collect("scene-drawer", 1, tmp_path / "d", image_size=300)
