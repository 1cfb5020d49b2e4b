"""Tests of brute force, GMS, the thesis's outlier filter and the segmentation filter (3.7.2, 5.2)."""

from dataclasses import replace

import cv2
import numpy as np
import pytest

from litebot.keypoints import detect, textured_image
from litebot.matching import (DescriptorError, Matches, ShapeError, brute_force, gms, gms_inliers,
                              image_size, match_pipeline, outlier_filter, segmentation_filter)


def warped_pair(height, width, angle_deg, shift, seed=4):
    """(live, demo, A): the live image is the demo image moved by the affine map A (cv2 pixels)."""
    demo = textured_image(height, width, seed=seed)
    A = cv2.getRotationMatrix2D((width / 2, height / 2), angle_deg, 1.0)
    A[:, 2] += shift
    return cv2.warpAffine(demo, A, (width, height)), demo, A


def match_error(uv_live, uv_demo, A):
    """Pixel distance between each demo end and where the true motion sends it back from live."""
    Ainv = cv2.invertAffineTransform(A)
    pred = (uv_live - 0.5) @ Ainv[:, :2].T + Ainv[:, 2] + 0.5
    return np.linalg.norm(pred - uv_demo, axis=1)


@pytest.fixture(scope="module")
def rotated():
    live, demo, A = warped_pair(512, 512, 12.0, (20, 10))
    return detect(live, nfeatures=2500), detect(demo, nfeatures=2500), A


def test_brute_force_candidates_and_cross_check(rotated):
    f_live, f_demo, A = rotated
    m = brute_force(f_live, f_demo)
    assert isinstance(m, Matches) and m
    assert len(m.query) == len(f_live) and list(m.masks) == ["cross_check"]
    assert np.array_equal(m.uv_live, f_live.uv[m.query])
    assert np.array_equal(m.uv_demo, f_demo.uv[m.train])
    # cross check = mutual nearest neighbours, as OpenCV's own crossCheck matcher finds them
    ref = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True).match(f_live.descriptors, f_demo.descriptors)
    assert {(d.queryIdx, d.trainIdx) for d in ref} == set(zip(m.query[m.final], m.train[m.final]))
    assert m.counts["candidates"] == len(f_live) and m.counts["cross_check"] == len(ref)
    assert "brute_force" in m.seconds



def test_brute_force_by_one_table_matches_opencvs_search_both_ways(rotated, monkeypatch):
    """The Hamming table (one for both directions) and OpenCV's batchDistance, run each way,
    choose the same candidates and mutual pairs, ties included (descriptors drawn from a few
    distinct rows, so most distances tie), and a pair of complements (256 bits apart) stays the
    farthest."""
    from litebot import matching

    def first(f, n):
        return replace(f, uv=f.uv[:n], descriptors=f.descriptors[:n], size=f.size[:n],
                       angle=f.angle[:n], response=f.response[:n], octave=f.octave[:n])

    rng = np.random.default_rng(7)
    f_live, f_demo = first(rotated[0], 900), first(rotated[1], 800)  # a table's size
    rows = rng.integers(0, 256, (6, 32), dtype=np.uint8)
    tied_live = replace(f_live, descriptors=rows[rng.integers(0, 6, len(f_live))])
    tied_demo = replace(f_demo, descriptors=rows[rng.integers(0, 6, len(f_demo))])
    far = replace(f_demo, descriptors=np.concatenate([~tied_live.descriptors[:1],
                                                      tied_demo.descriptors[1:]]))
    for a, b in ((f_live, f_demo), (tied_live, tied_demo), (tied_live, far)):
        by_table = brute_force(a, b)
        monkeypatch.setattr(matching, "HAMMING_TABLE_PAIRS", 0)
        by_opencv = brute_force(a, b)
        monkeypatch.undo()
        assert matching._hamming_table(a.descriptors, b.descriptors) is not None
        assert np.array_equal(by_table.train, by_opencv.train)
        assert np.array_equal(by_table.distance, by_opencv.distance)
        assert np.array_equal(by_table.final, by_opencv.final)



@pytest.mark.parametrize("width", [8, 24, 32, 40])
def test_hamming_table_counts_every_bit(width):
    """The table's distances are the bits in which two descriptors differ, for any number of
    64-bit words (odd ones too), up to all of them."""
    from litebot.matching import _hamming_table

    rng = np.random.default_rng(width)
    a = rng.integers(0, 256, (50, width), dtype=np.uint8)
    b = np.concatenate([rng.integers(0, 256, (40, width), dtype=np.uint8), ~a[:3]])
    bits = np.unpackbits(a[:, None, :] ^ b[None, :, :], axis=2).sum(axis=2)
    assert np.array_equal(_hamming_table(a, b), bits) and bits.max() == 8 * width


def test_ratio_stage(rotated):
    f_live, f_demo, A = rotated
    m = brute_force(f_live, f_demo, cross_check=False, ratio=0.7)
    assert list(m.masks) == ["ratio"]
    good = match_error(*m.kept(), A) < 3
    allm = match_error(m.uv_live, m.uv_demo, A) < 3
    assert good.mean() > allm.mean()


def test_gms_keeps_mostly_correct_matches(rotated):
    f_live, f_demo, A = rotated
    m = brute_force(f_live, f_demo)
    before = (match_error(*m.kept(), A) < 3).mean()
    mask = gms(m)
    assert mask.dtype == bool and mask.shape == m.final.shape
    assert not (mask & ~m.final).any()  # never revives a removed candidate
    after = match_error(m.uv_live[mask], m.uv_demo[mask], A) < 3
    assert mask.sum() > 300 and after.mean() > 0.95 and after.mean() > before


def test_gms_on_a_non_square_pair_uses_width_height():
    live, demo, A = warped_pair(300, 800, 6.0, (25, -10), seed=5)
    m = brute_force(detect(live, nfeatures=3000), detect(demo, nfeatures=3000))
    assert image_size(live.shape) == (800, 300) and image_size((300, 800)) == (800, 300)
    ours = gms(m)  # takes the shapes from the features: (H, W) -> (W, H)
    assert np.array_equal(ours, gms(m, live.shape, demo.shape))
    idx = np.flatnonzero(m.final)
    kl = cv2.KeyPoint.convert((m.uv_live[idx] - 0.5).astype(np.float32))
    kd = cv2.KeyPoint.convert((m.uv_demo[idx] - 0.5).astype(np.float32))
    dm = [cv2.DMatch(i, i, 0.0) for i in range(len(idx))]
    right = cv2.xfeatures2d.matchGMS((800, 300), (800, 300), kl, kd, dm)
    wrong = cv2.xfeatures2d.matchGMS((300, 800), (300, 800), kl, kd, dm)  # the thesis's shape[:2]
    assert ours.sum() == len(right)
    assert np.array_equal(ours, gms(m, implementation="opencv"))  # the thesis's matchGMS itself
    assert abs(len(wrong) - len(right)) > 0.2 * len(right)
    with pytest.raises(ValueError, match="implementation must be one of"):
        gms(m, implementation="cuda")
    assert (match_error(m.uv_live[ours], m.uv_demo[ours], A) < 3).mean() > 0.95


def opencv_gms(pt_live, pt_demo, size_live, size_demo, **kw):
    kl = cv2.KeyPoint.convert(pt_live.astype(np.float32))
    kd = cv2.KeyPoint.convert(pt_demo.astype(np.float32))
    dm = [cv2.DMatch(i, i, 0.0) for i in range(len(pt_live))]
    mask = np.zeros(len(pt_live), bool)
    mask[[d.queryIdx for d in cv2.xfeatures2d.matchGMS(size_live, size_demo, kl, kd, dm, **kw)]] = True
    return mask


@pytest.mark.parametrize("seed", range(40))
def test_gms_inliers_agree_with_opencv(seed):
    # clusters of matches moved together (some turned by 90 degrees), random ones among them,
    # points snapped to cell borders now and then, images of different sizes
    rng = np.random.default_rng(seed)
    size_live = [(512, 512), (640, 480), (300, 800), (97, 61)][seed % 4]
    size_demo = size_live if seed % 2 else tuple(int(v) for v in rng.integers(40, 1200, 2))
    (w, h), (w2, h2) = size_live, size_demo
    n, k = int(rng.choice([3, 40, 150, 800])), int(rng.integers(1, 25))
    centres = rng.uniform(0, [w - 1, h - 1], (k, 2))
    live = np.clip(centres[rng.integers(0, k, n)] + rng.normal(0, rng.uniform(1, 30), (n, 2)),
                   0, [w - 1, h - 1])
    if seed % 4 == 0:
        live = np.clip(np.round(live / (w / 40)) * (w / 40), 0, [w - 1, h - 1])
    step = rng.integers(-3, 4, (k, 2)) * np.array([w2 / 20, h2 / 20])
    demo = live * [w2 / w, h2 / h] + step[rng.integers(0, k, n)] + rng.normal(0, 5, (n, 2))
    if seed % 5 == 0:
        demo = (demo - [w2 / 2, h2 / 2]) @ np.array([[0, -1], [1, 0]]).T + [w2 / 2, h2 / 2]
    wrong = rng.random(n) < rng.uniform(0, 0.6)
    demo[wrong] = rng.uniform(0, [w2 - 1, h2 - 1], (wrong.sum(), 2))
    demo = np.clip(demo, 0, [w2 - 1, h2 - 1])
    factor = float(rng.choice([6.0, 3.0, 1.0]))
    for rotation, scale in ((False, False), (True, False), (False, True), (True, True)):
        ours = gms_inliers(live, demo, size_live, size_demo, rotation, scale, factor)
        ref = opencv_gms(live, demo, size_live, size_demo, withRotation=rotation,
                         withScale=scale, thresholdFactor=factor)
        assert np.array_equal(ours, ref), (rotation, scale, ours.sum(), ref.sum())


def test_gms_agrees_with_opencv_on_real_matches(rotated):
    m = brute_force(*rotated[:2])
    idx = np.flatnonzero(m.final)
    ref = opencv_gms(m.uv_live[idx] - 0.5, m.uv_demo[idx] - 0.5, (512, 512), (512, 512),
                     withRotation=True)
    assert ref.sum() > 300 and np.array_equal(gms(m, with_rotation=True)[idx], ref)


def test_gms_bad_shape(rotated):
    m = brute_force(*rotated[:2])
    with pytest.raises(ShapeError):
        gms(m, (512,), (512, 512))


def inject_group(uv_live, uv_demo, share, vector, rng):
    """Replace a spatially coherent group of matches by a common wrong displacement (Fig. 3.10)."""
    n = len(uv_live)
    order = np.argsort(uv_live[:, 0])  # the leftmost matches: a coherent patch
    bad = np.zeros(n, bool)
    bad[order[: int(share * n)]] = True
    uv_demo = uv_demo.copy()
    uv_demo[bad] = uv_live[bad] + vector + rng.normal(0, 0.5, (bad.sum(), 2))
    return uv_demo, bad


def test_outlier_filter_drops_an_injected_coherent_group(rng):
    live, demo, A = warped_pair(512, 512, 0.0, (30, 30))  # diagonal motion, as in Figure 3.10
    m = match_pipeline(detect(live, nfeatures=2500), detect(demo, nfeatures=2500),
                       use_outlier_filter=False)
    uv_live, uv_demo = m.kept()
    # cv2 moved the image by +30 px: demo = live - 30, so the vectors point up-left.
    uv_demo_bad, bad = inject_group(uv_live, uv_demo, 0.15, np.array([-55.0, 0.0]), rng)
    res = outlier_filter(uv_live, uv_demo_bad)
    assert not res.mask[bad].any()            # the whole wrong group goes
    assert res.mask[~bad].mean() > 0.98       # the correct matches stay
    assert res.split == res.mask.sum() and res.split in res.spikes + 1
    n = len(uv_live)
    assert res.deviation.shape == (n,) and res.difference.shape == (n - 1,)
    assert np.all(np.diff(res.deviation) >= 0)
    assert np.isclose(res.mean_angle, np.arctan2(-1, -1), atol=0.2)


def test_outlier_filter_keeps_a_pure_rotation():
    live, demo, A = warped_pair(512, 512, 10.0, (0, 0))  # Figure 3.12: a rotated object
    m = match_pipeline(detect(live, nfeatures=2500), detect(demo, nfeatures=2500))
    res = m.details["outlier"]
    assert res.n_removed <= 0.02 * len(res.mask)
    assert np.percentile(res.difference, 99) < res.threshold  # a smooth curve (Figure 3.13)


def test_outlier_filter_max_share_protects_a_large_group(rng):
    uv_live = rng.uniform(0, 500, (200, 2))
    uv_demo = uv_live + [20.0, 20.0] + rng.normal(0, 0.3, (200, 2))
    uv_demo_bad, bad = inject_group(uv_live, uv_demo, 0.4, np.array([40.0, 0.0]), rng)
    res = outlier_filter(uv_live, uv_demo_bad, max_share=0.3)
    assert len(res.spikes) >= 1 and res.n_removed == 0  # 40% is no outlier group
    res = outlier_filter(uv_live, uv_demo_bad, max_share=0.5)
    assert np.array_equal(res.mask, ~bad)


def test_outlier_filter_scans_spikes_left_to_right(rng):
    # symmetric about 0 rad, so the circular mean is 0: 60% deviate by 0, 30% by 0.5 rad and
    # 10% by 1.5 rad from it.
    n = 100
    ang = np.r_[np.zeros(60), np.full(15, 0.5), np.full(15, -0.5), np.full(5, 1.5), np.full(5, -1.5)]
    live = rng.uniform(0, 100, (n, 2))
    demo = live + 30 * np.c_[np.cos(ang), np.sin(ang)]
    res = outlier_filter(live, demo, max_share=0.3)
    # the first spike would remove 40% (> 30%), so the second one, removing 10%, is taken
    assert len(res.spikes) == 2 and res.n_removed == 10 and not res.mask[90:].any()


def test_outlier_filter_small_and_bad_inputs():
    res = outlier_filter(np.zeros((0, 2)), np.zeros((0, 2)))
    assert res.mask.shape == (0,) and res.split == 0
    res = outlier_filter([[0, 0]], [[0, 0]])
    assert res.mask.all()
    with pytest.raises(ShapeError):
        outlier_filter(np.zeros((3, 2)), np.zeros((4, 2)))


def test_segmentation_filter():
    seg_live = np.zeros((10, 20), int)
    seg_live[:, 10:] = 2
    seg_demo = np.zeros((12, 12), int)
    seg_demo[:6] = 2
    uv_live = np.array([[15.5, 5.5], [15.5, 5.5], [2.5, 2.5], [2.5, 2.5], [25.0, 5.0]])
    uv_demo = np.array([[3.5, 2.5], [3.5, 9.5], [3.5, 9.5], [3.5, 2.5], [3.5, 2.5]])
    keep = segmentation_filter(uv_live, uv_demo, seg_live, seg_demo)
    assert keep.tolist() == [True, False, True, False, False]  # last: outside the live image
    keep = segmentation_filter(uv_live, uv_demo, seg_live, seg_demo, background=0)
    assert keep.tolist() == [True, False, False, False, False]
    # boolean foreground masks work as label maps too
    keep = segmentation_filter(uv_live, uv_demo, seg_live > 0, seg_demo > 0, background=False)
    assert keep.tolist() == [True, False, False, False, False]
    with pytest.raises(ShapeError):
        segmentation_filter(uv_live, uv_demo, np.zeros((10, 20, 3)), seg_demo)


def test_pipeline_with_segmentation_removes_cross_object_matches(rotated):
    f_live, f_demo, A = rotated
    h, w = f_live.image_shape
    # label the two images so that matches of the right half only stay on the same object
    seg_live = np.zeros((h, w), int)
    seg_live[:, w // 2:] = 1
    seg_demo = np.zeros((h, w), int)
    m = match_pipeline(f_live, f_demo, seg_live=seg_live, seg_demo=seg_demo)
    assert list(m.masks) == ["cross_check", "gms", "segmentation", "outlier"]
    live, _ = m.kept()
    assert (live[:, 0] < w // 2).all()
    counts = list(m.counts.values())
    assert counts == sorted(counts, reverse=True)
    assert set(m.seconds) == {"brute_force", "cross_check", "gms", "segmentation", "outlier"}
    with pytest.raises(ShapeError, match="seg_live"):
        match_pipeline(f_live, f_demo, seg_live=seg_live[:-1], seg_demo=seg_demo)


def test_mismatched_image_sizes_still_match():
    demo = textured_image(400, 400, seed=8)
    live = cv2.resize(demo, (300, 300))[20:280, 10:290]  # smaller, cropped view: 260 x 280
    m = match_pipeline(detect(live, nfeatures=2000), detect(demo, nfeatures=2000),
                       gms_params=dict(with_scale=True))
    assert m.shape_live == (260, 280) and m.shape_demo == (400, 400)
    uv_live, uv_demo = m.kept()
    assert len(uv_live) > 50
    pred = (uv_live + [10, 20]) * 400 / 300
    assert np.median(np.linalg.norm(pred - uv_demo, axis=1)) < 2.0


def test_descriptor_errors(rotated):
    f_live, f_demo, _ = rotated
    img = textured_image(256, 256, seed=1)
    sift = detect(img, "sift")
    with pytest.raises(DescriptorError, match="differ"):
        brute_force(f_live, sift)
    with pytest.raises(DescriptorError, match="needs float32"):
        brute_force(f_live, f_demo, norm="l2")
    with pytest.raises(DescriptorError, match="needs uint8"):
        brute_force(sift, sift, norm="hamming")
    as64 = sift.__class__(**{**sift.__dict__, "descriptors": sift.descriptors.astype(np.float64)})
    with pytest.raises(DescriptorError, match="fit neither"):
        brute_force(as64, as64)
    m = brute_force(sift, detect(np.roll(img, 5, axis=1), "sift"))  # SIFT + L2 works
    assert m and m.distance.dtype == np.float64


def test_no_keypoints_on_one_side(rotated):
    f_live = rotated[0]
    blank = detect(np.full((512, 512), 90, np.uint8))
    for m in (brute_force(f_live, blank), match_pipeline(blank, f_live)):
        assert not m and len(m.query) == 0 and "no keypoints" in m.message
        assert "blank" in m.message


def test_stage_that_removes_everything_is_falsy(rotated):
    m = brute_force(*rotated[:2])
    m2 = m.with_stage("nothing", np.zeros(len(m.query), bool))
    assert not m2 and "nothing" in m2.message and m2.counts["nothing"] == 0
    with pytest.raises(ShapeError):
        m.with_stage("bad", np.ones(3, bool))


def test_the_outlier_filters_cap_is_the_share_it_applies():
    """``OutlierResult.max_removed`` is the most a taken split removes: floor(max_share * n),
    with no rounding up where ``max_share * n`` falls just below a whole number."""
    from litebot.matching import outlier_filter

    rng = np.random.default_rng(3)
    for n, share in [(10, 0.3), (100, 0.29), (7, 0.5), (40, 0.0)]:
        uv_live = rng.uniform(0, 100, (n, 2))
        uv_demo = uv_live + [5.0, 0.0]
        uv_demo[: n // 2] += rng.normal(0, 20, (n // 2, 2))  # half of them anywhere
        result = outlier_filter(uv_live, uv_demo, threshold=1e-3, max_share=share)
        assert result.max_removed == int(np.floor(share * n))
        assert result.n_removed <= result.max_removed
