"""The ten operators: semantics of method section 2, validation, and their properties."""

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from pytest_wmrobust import degradations, strategies
from pytest_wmrobust.degradations.frames import scale_odd
from pytest_wmrobust.degradations.visual import line_kernel


def frame(seed=0, shape=(224, 224, 3), low=0):
    return np.random.default_rng(seed).integers(low, 256, shape, dtype=np.uint8)


frames = st.tuples(st.integers(8, 96), st.integers(8, 96), st.integers(0, 2**16)).map(
    lambda hws: frame(hws[2], (hws[0], hws[1], 3))
)


def test_conditions_in_table_order():
    assert degradations.CONDITIONS == (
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
    assert degradations.CONDITIONS[:5] == degradations.VISUAL
    assert degradations.CONDITIONS[5:] == degradations.TEMPORAL


@pytest.mark.parametrize(
    "name, params",
    [
        ("low_light", {"gain": 0.2}),
        ("overexposure", {"factor": 2.2}),
        ("motion_blur", {"kernel": 11, "angle": 0.0}),
        ("transient_occlusion", {"size": 45, "segment": 5, "p": 0.8}),
        ("water_drop", {"droplets": 8, "coverage": 0.2}),
        ("frame_loss", {"p": 0.4}),
        ("substitution_prior", {"position": 1, "p": 1.0}),
        ("substitution_current", {"p": 1.0}),
        ("delay_5", {"steps": 5}),
        ("delay_10", {"steps": 10}),
    ],
)
def test_defaults_are_table_1(name, params):
    cond = degradations.make(name)
    assert cond.name == name and cond.params == params
    assert cond.family == ("visual" if name in degradations.VISUAL else "temporal")
    assert isinstance(cond.params, dict) and cond.to_dict()["params"] == params


def test_unknown_condition_names_the_allowed():
    with pytest.raises(ValueError, match=r"unknown condition 'fog'; allowed: low_light, overexposure"):
        degradations.make("fog")


@pytest.mark.parametrize(
    "name, params, message",
    [
        ("low_light", {"gain": 1.5}, r"'gain'=1.5 is out of range; valid: numbers in \[0.0, 1.0\]"),
        ("low_light", {"gain": float("nan")}, r"'gain'=nan is not finite"),
        ("low_light", {"gain": "dark"}, r"'gain'='dark' is not a number"),
        ("motion_blur", {"kernel": 10}, r"'kernel'=10 is even; valid: odd integers in \[1, 63\]"),
        ("motion_blur", {"kernel": 65}, r"'kernel'=65 is out of range"),
        ("transient_occlusion", {"size": 4.5}, r"'size'=4.5 is not an integer"),
        ("motion_blur", {"kernel": float("inf")}, r"'kernel'=inf is not finite; valid: odd integers in \[1, 63\]"),
        ("delay_5", {"steps": float("nan")}, r"'steps'=nan is not finite"),
        ("frame_loss", {"p": -0.1}, r"'p'=-0.1 is out of range; valid: numbers in \[0.0, 1.0\]"),
        ("delay_5", {"steps": True}, r"'steps'=True is not a number"),
        ("delay_10", {"delay": 3}, r"unknown parameter\(s\) 'delay'; allowed: steps"),
    ],
)
def test_bad_parameters_name_value_and_range(name, params, message):
    with pytest.raises(ValueError, match=message):
        degradations.make(name, **params)


def test_numpy_scalars_are_accepted():
    assert degradations.make("low_light", gain=np.float32(0.5)).params["gain"] == 0.5
    assert degradations.make("delay_5", steps=np.int64(3)).params["steps"] == 3


@pytest.mark.parametrize("name", degradations.VISUAL)
@pytest.mark.parametrize(
    "bad, message",
    [
        (np.zeros((8, 8, 3), np.float32), "dtype must be uint8"),
        (np.zeros((8, 8), np.uint8), r"shape HxWx3"),
        (np.zeros((8, 8, 4), np.uint8), r"shape HxWx3"),
        (np.zeros((9, 8, 3), np.uint8), r"differs from the episode's frame shape"),
        ([[0]], "numpy array"),
    ],
)
def test_bad_frames_are_clear_errors(name, bad, message):
    episode = degradations.make(name).episode(0, (8, 8, 3))
    with pytest.raises(ValueError, match=message):
        episode.apply(bad, 0)


@pytest.mark.parametrize("name", degradations.VISUAL)
def test_bad_frame_shape_and_step(name):
    cond = degradations.make(name)
    with pytest.raises(ValueError, match="frame_shape must be"):
        cond.episode(0, (8, 8))
    with pytest.raises(ValueError, match=r"env step t must be an integer, got 1\.5"):
        cond.episode(0, (8, 8, 3)).apply(frame(0, (8, 8, 3)), 1.5)


NEUTRAL = {
    "low_light": {"gain": 1.0},
    "overexposure": {"factor": 1.0},
    "motion_blur": {"kernel": 1},
    "transient_occlusion": {"p": 0.0},
    "water_drop": {"coverage": 0.0},
}


@pytest.mark.parametrize("name", degradations.VISUAL)
@given(image=frames, seed=st.integers(0, 2**32), t=st.integers(0, 500))
def test_neutral_visual_setting_is_identity(name, image, seed, t):
    out = degradations.make(name, **NEUTRAL[name]).episode(seed, image.shape).apply(image, t)
    assert out.dtype == np.uint8 and np.array_equal(out, image) and out is not image


@given(cond=strategies.conditions(family="visual"), image=frames, seed=st.integers(0, 2**32), t=st.integers(0, 300))
def test_visual_output_shape_dtype_and_input_untouched(cond, image, seed, t):
    before = image.copy()
    out = cond.episode(seed, image.shape).apply(image, t)
    assert out.shape == image.shape and out.dtype == np.uint8
    assert np.array_equal(image, before)


@given(cond=strategies.conditions(family="visual"), seed=st.integers(0, 2**32), t=st.integers(0, 300))
def test_same_seed_same_frame(cond, seed, t):
    image = frame(1, (40, 48, 3))
    first = cond.episode(seed, image.shape).apply(image, t)
    assert np.array_equal(first, cond.episode(seed, image.shape).apply(image, t))


@given(image=frames, g1=st.floats(0, 1), g2=st.floats(0, 1))
def test_low_light_is_monotone_in_gain(image, g1, g2):
    lo, hi = sorted((g1, g2))
    dark = degradations.make("low_light", gain=lo).episode(0, image.shape).apply(image, 0)
    bright = degradations.make("low_light", gain=hi).episode(0, image.shape).apply(image, 0)
    assert (dark <= bright).all()


def test_low_light_and_overexposure_formulas():
    x = np.arange(256, dtype=np.uint8).reshape(16, 16, 1).repeat(3, axis=2)
    dark = degradations.make("low_light").episode(0, x.shape).apply(x, 0)
    bright = degradations.make("overexposure").episode(0, x.shape).apply(x, 0)
    xi = x.astype(np.int64)
    assert np.array_equal(dark, np.rint(0.2 * xi))
    assert np.array_equal(bright, np.clip(np.rint(2.2 * xi), 0, 255))


def test_motion_blur_is_the_centred_line_kernel_with_reflect_101():
    image = frame(3)
    out = degradations.make("motion_blur").episode(0, image.shape).apply(image, 0)
    padded = np.pad(image.astype(np.float64), ((0, 0), (5, 5), (0, 0)), mode="reflect")  # numpy reflect = reflect-101
    expected = np.mean([padded[:, i : i + 224] for i in range(11)], axis=0)
    assert np.abs(out.astype(np.float64) - expected).max() <= 0.5 + 1e-6


@pytest.mark.parametrize("angle", [0.0, 30.0, 45.0, 90.0, 135.0, 170.0])
@pytest.mark.parametrize("kernel", [3, 11, 21])
def test_motion_blur_cropped_kernel_matches_full_kernel(kernel, angle):
    """At 224 px and at 64 px (where the kernel scales down, to the identity for 3 px), the cropped filter is
    the full line kernel's filter."""
    cond = degradations.make("motion_blur", kernel=kernel, angle=angle)
    for side in (224, 64):
        image = frame(4, (side, side, 3))
        length = scale_odd(kernel, side)
        full = cv2.filter2D(image, -1, line_kernel(length, angle), borderType=cv2.BORDER_REFLECT_101)
        out = cond.episode(0, image.shape).apply(image, 0)
        assert np.abs(out.astype(int) - (image if length == 1 else full)).max() <= 1, (side, length)


def test_line_kernel_has_unit_sum_and_point_symmetry():
    for angle in (0.0, 30.0, 45.0, 90.0, 135.0):
        k = line_kernel(11, angle)
        assert np.isclose(k.sum(), 1.0) and np.allclose(k, k[::-1, ::-1], atol=1e-6)
    assert np.count_nonzero(line_kernel(11, 0.0)[5]) == 11 and np.count_nonzero(line_kernel(11, 0.0)) == 11
    assert np.count_nonzero(line_kernel(11, 90.0)[:, 5]) == 11


def test_spatial_parameters_scale_with_width():
    assert scale_odd(11, 224) == 11 and scale_odd(11, 112) == 5 and scale_odd(11, 64) == 3 and scale_odd(1, 64) == 1
    episode = degradations.make("transient_occlusion", p=1.0).episode(0, (112, 112, 3))
    assert episode.patch(0)[2] == round(45 * 112 / 224)


@given(seed=st.integers(0, 2**32), t=st.integers(0, 400), size=st.integers(1, 224), p=st.floats(0.01, 1))
def test_occluded_area_equals_patch_area_wherever_a_patch_is_on(seed, t, size, p):
    image = frame(seed % 7, low=1)  # no black pixels, so every zero is the patch
    episode = degradations.make("transient_occlusion", size=size, p=p).episode(seed, image.shape)
    out = episode.apply(image, t)
    box = episode.patch(t)
    black = (out == 0).all(axis=2)
    if box is None:
        assert np.array_equal(out, image)
    else:
        top, left, side = box
        assert black.sum() == size * size and black[top : top + side, left : left + side].all()


def test_occlusion_is_constant_within_a_segment_and_near_p():
    cond = degradations.make("transient_occlusion")
    on = []
    for seed in range(200):
        episode = cond.episode(seed, (224, 224, 3))
        assert len({episode.patch(t) for t in range(10, 15)}) == 1
        on.append(episode.patch(0) is not None)
    assert 0.7 < np.mean(on) < 0.9  # about one episode in five starts unoccluded


def test_pre_roll_frames_are_never_occluded():
    episode = degradations.make("transient_occlusion", p=1.0).episode(3, (64, 64, 3))
    image = frame(1, (64, 64, 3), low=1)
    assert all(episode.patch(t) is None and np.array_equal(episode.apply(image, t), image) for t in range(-30, 0))
    assert episode.patch(0) is not None


@given(seed=st.integers(0, 2**32), droplets=st.integers(1, 32), coverage=st.floats(0.01, 0.6))
def test_water_drop_coverage_within_one_point(seed, droplets, coverage):
    episode = degradations.make("water_drop", droplets=droplets, coverage=coverage).episode(seed, (96, 128, 3))
    assert abs(episode.coverage - coverage) <= 0.01


def test_water_drop_changes_only_droplet_pixels_and_is_fixed_per_episode():
    image = frame(5)
    episode = degradations.make("water_drop").episode(9, image.shape)
    a, b = episode.apply(image, 0), episode.apply(image, 77)
    assert np.array_equal(a, b)
    changed = (a != image).any(axis=2)
    assert not changed[~episode.mask].any() and changed[episode.mask].mean() > 0.5


def test_parameters_shrink_toward_their_neutral_value():
    """A failing draw shrinks to the mildest failing setting (the boundary), not to the most severe one."""
    from hypothesis import find, settings

    many = settings(max_examples=2000, database=None)
    assert find(strategies.params("low_light"), lambda p: p["gain"] < 0.3, settings=many)["gain"] == pytest.approx(
        0.299
    )
    assert find(strategies.params("overexposure"), lambda p: p["factor"] > 3.3, settings=many)[
        "factor"
    ] == pytest.approx(3.304)
    assert find(strategies.params("motion_blur"), lambda p: p["kernel"] > 9, settings=many)["kernel"] == 11
    assert find(strategies.params("delay_5"), lambda p: p["steps"] >= 4, settings=many)["steps"] == 4
