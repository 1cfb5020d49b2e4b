"""Tests of the depth-only foreground: table plane by RANSAC, then height above it."""


import numpy as np
import pytest

from litebot.camera import intrinsics
from litebot.foreground import foreground_from_depth
from litebot.keypoints import detect, textured_image
from litebot.lifting import DepthError


def tilted_table_with_box(n=512, tilt_deg=20.0, box_height=0.03, distance=0.8):
    """Depth of a plane tilted about the camera's x axis, with a box standing ``box_height`` on it.

    The box top is modelled as the plane shifted towards the camera; its footprint is a
    rectangle in the image. Returns depth, K, box mask, true normal (towards the camera), offset.
    """
    K = intrinsics(n, n, 60.0)
    th = np.radians(tilt_deg)
    normal = np.array([0.0, np.sin(th), -np.cos(th)])
    offset = -normal @ np.array([0.0, 0.0, distance])  # normal . p + offset = 0 on the table
    v, u = np.mgrid[0:n, 0:n] + 0.5
    ray = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones((n, n))], axis=-1)
    along = ray @ normal
    table = -offset / along
    top = -(offset - box_height) / along
    box = (np.abs(u - n / 2) < n / 8) & (np.abs(v - n / 2) < n / 10)
    return np.where(box, top, table).astype(np.float32), K, box, normal, offset


def test_box_on_a_tilted_table():
    depth, K, box, normal, offset = tilted_table_with_box()
    fg = foreground_from_depth(depth, K)
    assert fg and fg.message == ""
    assert np.array_equal(fg.mask, box)
    assert np.abs(fg.normal - normal).max() < 1e-4 and abs(fg.offset - offset) < 1e-4
    assert fg.offset > 0  # the camera stands on the normal's side
    assert abs(fg.inlier_share - (1 - box.mean())) < 1e-3
    assert np.allclose(fg.height[box], 0.03, atol=1e-4)


def test_margin_and_holes():
    depth, K, box, _, _ = tilted_table_with_box(n=256, box_height=0.004)
    assert not foreground_from_depth(depth, K, margin=0.005).mask.any()  # 4 mm is under 5 mm
    assert np.array_equal(foreground_from_depth(depth, K, margin=0.002).mask, box)
    depth = depth.copy()
    depth[:40] = 10.0          # background beyond the table
    depth[100:110, 100:110] = np.nan
    fg = foreground_from_depth(depth, K, margin=0.002)
    assert fg and not fg.mask[:40].any() and not fg.mask[100:110, 100:110].any()
    assert np.isnan(fg.height[:40]).all()


def test_seeded():
    # its speed (about 2-3 ms at 512 x 512) is measured by benchmarks/vision_stages.py
    depth, K, box, _, _ = tilted_table_with_box(n=512)
    a, b = foreground_from_depth(depth, K, rng=5), foreground_from_depth(depth, K, rng=5)
    assert np.array_equal(a.normal, b.normal) and np.array_equal(a.mask, b.mask)


def test_usable_as_a_keypoint_mask():
    depth, K, box, _, _ = tilted_table_with_box(n=256)
    fg = foreground_from_depth(depth, K)
    f = detect(textured_image(256, 256, seed=3), mask=fg.mask)
    assert f
    cols, rows = np.floor(f.uv).astype(int).T
    assert box[rows, cols].all()


def test_all_background_is_falsy():
    K = intrinsics(64, 64, 60.0)
    for depth in (np.full((64, 64), 10.0), np.full((64, 64), np.nan), np.zeros((64, 64))):
        fg = foreground_from_depth(depth, K, far=10.0)
        assert not fg and "all-background" in fg.message
        assert fg.mask.shape == (64, 64) and not fg.mask.any()


def test_no_dominant_plane(rng):
    K = intrinsics(64, 64, 60.0)
    depth = rng.uniform(0.3, 2.0, (64, 64))  # a cloud of unrelated depths
    fg = foreground_from_depth(depth, K)
    assert not fg and "no dominant plane" in fg.message


def test_wrong_shapes():
    K = intrinsics(64, 64, 60.0)
    with pytest.raises(DepthError):
        foreground_from_depth(np.ones((64, 64, 3)), K)
    with pytest.raises(DepthError):
        foreground_from_depth(np.ones(64), K)
    with pytest.raises(DepthError):
        foreground_from_depth(np.ones((64, 64), np.uint16), K)
    with pytest.raises(DepthError, match="K"):
        foreground_from_depth(np.ones((64, 64)), K[:2])


def test_specks_of_depth_noise_are_dropped():
    """2 mm of Gaussian depth noise lifts about one table pixel in 160 above the 5 mm margin, in
    specks of a pixel or two; they are dropped (but for those touching the box, which join
    its part), the box is kept whole."""
    import cv2

    depth, K, box, _, _ = tilted_table_with_box(n=256)
    rng = np.random.default_rng(7)
    noisy = (depth + rng.normal(0.0, 0.002, depth.shape)).astype(np.float32)
    raw = foreground_from_depth(noisy, K, min_part_px=0).mask
    assert (raw & ~box).sum() > 100  # the specks, without the filter
    fg = foreground_from_depth(noisy, K)
    near_box = cv2.dilate(box.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    assert not (fg.mask & ~near_box).any()
    assert (fg.mask & box).sum() >= 0.99 * box.sum()


def test_small_parts_are_dropped_as_on_the_whole_image():
    """:func:`litebot.foreground._drop_small_parts` labels the mask's bounding box only: the
    same pixels survive as when the whole image is labelled, on random blobs and specks."""
    import cv2

    from litebot.foreground import _drop_small_parts

    rng = np.random.default_rng(6)
    for trial in range(200):
        h, w = rng.integers(4, 300, size=2)
        mask = rng.random((h, w)) < rng.choice([0.0, 0.002, 0.05])
        for _ in range(rng.integers(0, 4)):
            y, x = rng.integers(0, h), rng.integers(0, w)
            mask[y:y + rng.integers(1, 40), x:x + rng.integers(1, 40)] = True
        _, labels, stats, _ = cv2.connectedComponentsWithStats(mask.view(np.uint8), connectivity=8)
        small = stats[:, cv2.CC_STAT_AREA] < 16
        small[0] = False
        whole = mask & ~small[labels]
        _drop_small_parts(mask, 16)
        assert np.array_equal(mask, whole), trial
