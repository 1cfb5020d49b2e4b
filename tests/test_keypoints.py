"""Tests of ORB / SIFT keypoint extraction (thesis 3.7.1) and its bad inputs."""

import cv2
import numpy as np
import pytest

from litebot.keypoints import (ORB_DEFAULTS, SIFT_DEFAULTS, THESIS_ORB, Features, ImageError, detect,
                               textured_image)


@pytest.fixture(scope="module")
def image():
    return textured_image(384, 512, seed=2)


def test_orb_features(image):
    f = detect(image, nfeatures=800)
    assert isinstance(f, Features) and f
    assert 100 < len(f) <= 800
    assert f.uv.shape == (len(f), 2) and f.uv.dtype == np.float64
    assert f.descriptors.shape == (len(f), 32) and f.descriptors.dtype == np.uint8
    assert f.method == "orb" and f.params["nfeatures"] == 800 and f.params["fastThreshold"] == 0
    assert f.image_shape == (384, 512) and f.seconds > 0 and f.message == ""
    assert (f.uv[:, 0] > 0).all() and (f.uv[:, 0] < 512).all()
    assert (f.uv[:, 1] > 0).all() and (f.uv[:, 1] < 384).all()


def test_uv_is_cv2_pt_plus_half(image):
    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    kps = cv2.ORB_create(**{**ORB_DEFAULTS, "nfeatures": 300}).detect(gray)
    f = detect(image, nfeatures=300)
    pts = np.array([k.pt for k in kps])
    assert np.allclose(f.uv, pts + 0.5)
    back = np.array([k.pt for k in f.cv_keypoints()])
    assert np.allclose(back, pts, atol=1e-4)


def test_sift_features(image):
    f = detect(image, "sift", nfeatures=300)
    assert f and f.method == "sift" and len(f) <= 300
    assert f.descriptors.dtype == np.float32 and f.descriptors.shape[1] == 128
    assert set(f.params) == set(SIFT_DEFAULTS)


def test_fast_threshold_controls_the_count(image):
    few = detect(image, nfeatures=10000, fastThreshold=60)
    many = detect(image, **THESIS_ORB)
    assert len(many) > len(few)
    assert THESIS_ORB == dict(nfeatures=10000, fastThreshold=0)


def test_all_orb_parameters_are_passed(image):
    params = dict(nfeatures=500, scaleFactor=1.3, nlevels=4, edgeThreshold=15, firstLevel=0,
                  WTA_K=3, scoreType=cv2.ORB_FAST_SCORE, patchSize=15, fastThreshold=5)
    f = detect(image, **params)
    assert f and f.params == params
    assert f.octave.max() < 4


def test_rgba_and_gray_agree(image):
    rgba = np.dstack([image, np.full(image.shape[:2], 255, np.uint8)])
    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    a, b = detect(rgba, nfeatures=300), detect(gray, nfeatures=300)
    assert np.allclose(a.uv, b.uv)


def test_mask_restricts_detection(image):
    mask = np.zeros(image.shape[:2], bool)
    mask[100:250, 200:400] = True
    f = detect(image, mask=mask)
    assert f
    cols, rows = np.floor(f.uv).astype(int).T
    assert mask[rows, cols].all()
    empty = detect(image, mask=np.zeros_like(mask))
    assert not empty and "mask is empty" in empty.message


def test_blank_image_is_falsy_with_message():
    for method in ("orb", "sift"):
        f = detect(np.full((128, 128, 3), 77, np.uint8), method)
        assert not f and len(f) == 0 and "blank" in f.message
        assert f.descriptors.shape == (0, 32 if method == "orb" else 128)


def test_image_without_keypoints():
    smooth = np.tile(np.linspace(0, 255, 200).astype(np.uint8), (200, 1))  # a gentle ramp
    f = detect(smooth)
    assert not f and "no keypoints" in f.message
    assert f.uv.shape == (0, 2)


@pytest.mark.parametrize("bad, fragment", [
    (np.zeros((0, 0), np.uint8), "empty"),
    (np.zeros((0, 10, 3), np.uint8), "empty"),
    (np.zeros((64, 64), np.float32), "uint8"),
    (np.zeros((64, 64, 3), np.float64), "uint8"),
    (np.zeros((64, 64, 2), np.uint8), "shape"),
    (np.zeros((4, 64, 64, 3), np.uint8), "shape"),
    (np.zeros(64, np.uint8), "shape"),
])
def test_bad_images_raise_image_error(bad, fragment):
    with pytest.raises(ImageError, match=fragment):
        detect(bad)


def test_bad_mask_and_parameters(image):
    with pytest.raises(ImageError, match="mask shape"):
        detect(image, mask=np.ones((10, 10), bool))
    with pytest.raises(TypeError, match="unknown orb parameter"):
        detect(image, contrastThreshold=0.1)
    with pytest.raises(ValueError, match="method"):
        detect(image, method="surf")


def test_a_reused_detector_gives_what_a_fresh_one_gives():
    # detect() keeps one OpenCV detector per parameter set; its output must not depend on the
    # calls before it
    from litebot.keypoints import DEFAULTS, textured_image, to_gray

    a_img, b_img = textured_image(200, 240, seed=3), textured_image(200, 240, seed=4)
    detect(b_img, nfeatures=300)
    a = detect(a_img, nfeatures=300)
    kps, desc = cv2.ORB_create(**{**DEFAULTS["orb"], "nfeatures": 300}).detectAndCompute(
        to_gray(a_img), None)
    assert np.array_equal(a.descriptors, desc)
    assert np.array_equal(a.uv, cv2.KeyPoint.convert(kps).astype(float) + 0.5)
