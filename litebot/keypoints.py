"""Keypoint extraction with ORB or SIFT (thesis 3.7.1).

Conventions
-----------
- Keypoints are returned in this package's continuous pixel coordinates ``uv = (u, v)``: u along
  columns, v along rows, pixel centres at ``+0.5`` (see :mod:`litebot.camera`). OpenCV's
  ``KeyPoint.pt`` puts pixel centres at integer values, so ``uv = pt + 0.5`` and ``pt = uv - 0.5``.
- Images are ``uint8``: grey ``(H, W)``, RGB ``(H, W, 3)`` or RGBA ``(H, W, 4)`` (PyBullet's
  camera returns RGBA). Colour images are converted to grey before detection.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import cv2
import numpy as np

#: Our ORB defaults. OpenCV's own ``fastThreshold=20`` leaves a rendered scene with only a few
#: hundred corners whatever ``nfeatures`` says (measured: 200-800); ``fastThreshold=0`` lets
#: ``nfeatures`` decide (about 5,000-7,400 on a 1024x1024 view). 5,000 keeps brute force matching,
#: which is quadratic, near 0.1 s a pair.
ORB_DEFAULTS = dict(nfeatures=5000, scaleFactor=1.2, nlevels=8, edgeThreshold=31, firstLevel=0,
                    WTA_K=2, scoreType=cv2.ORB_HARRIS_SCORE, patchSize=31, fastThreshold=0)

#: The setting of the thesis's implementation: 10,000 features with FAST's threshold at 0, which is
#: also what OpenCV's GMS documentation recommends ("set FastThreshold to 0 ... We use 10000").
#: The thesis text (3.7.1, 4.2) names no parameters; pass ``detect(img, **THESIS_ORB)``.
THESIS_ORB = dict(nfeatures=10000, fastThreshold=0)

#: OpenCV's SIFT defaults (Lowe 2004), every one exposed.
SIFT_DEFAULTS = dict(nfeatures=0, nOctaveLayers=3, contrastThreshold=0.04, edgeThreshold=10.0,
                     sigma=1.6)

DEFAULTS = {"orb": ORB_DEFAULTS, "sift": SIFT_DEFAULTS}


class ImageError(ValueError):
    """An image of the wrong type or shape was given to a keypoint detector."""


@dataclass(frozen=True)
class Features:
    """Keypoints and descriptors of one image.

    Attributes
    ----------
    uv : ndarray of shape (N, 2)
        Keypoint positions, continuous pixel coordinates (centres at +0.5; ``uv = cv2 pt + 0.5``).
    descriptors : ndarray of shape (N, P)
        ``uint8`` with P = 32 bytes (256 bits) for ORB, ``float32`` with P = 128 for SIFT.
    size : ndarray of shape (N,)
        Diameter of each keypoint's neighbourhood, pixels.
    angle : ndarray of shape (N,)
        Keypoint orientation, degrees (OpenCV's convention; -1 when not defined).
    response : ndarray of shape (N,)
        Detector score.
    octave : ndarray of shape (N,)
        Pyramid level (as OpenCV packs it).
    method : str
        ``"orb"`` or ``"sift"``.
    params : dict
        The detector parameters actually used (defaults merged with overrides).
    image_shape : tuple of int
        ``(H, W)`` of the image the keypoints came from (GMS needs it).
    seconds : float
        Wall time of detection and description.
    message : str
        Why there are no keypoints, when there are none; empty otherwise.

    A ``Features`` with no keypoints is falsy.
    """

    uv: np.ndarray
    descriptors: np.ndarray
    size: np.ndarray
    angle: np.ndarray
    response: np.ndarray
    octave: np.ndarray
    method: str
    params: dict = field(default_factory=dict)
    image_shape: tuple = (0, 0)
    seconds: float = 0.0
    message: str = ""

    def __len__(self) -> int:
        return len(self.uv)

    def __bool__(self) -> bool:
        return len(self.uv) > 0

    def cv_keypoints(self) -> tuple:
        """The keypoints as ``cv2.KeyPoint`` objects (OpenCV coordinates, ``pt = uv - 0.5``)."""
        pts = (self.uv - 0.5).astype(np.float32)
        return cv2.KeyPoint.convert(pts, size=1.0) if len(pts) else ()


def _empty(method: str, params: dict, shape: tuple, seconds: float, message: str) -> Features:
    width = 32 if method == "orb" else 128
    dtype = np.uint8 if method == "orb" else np.float32
    z = np.zeros(0)
    return Features(np.zeros((0, 2)), np.zeros((0, width), dtype), z, z, z, np.zeros(0, int),
                    method, params, shape, seconds, message)


def to_gray(image: np.ndarray) -> np.ndarray:
    """Check an image and convert it to a grey ``uint8`` array of shape (H, W).

    Raises
    ------
    ImageError
        If the image is empty, not ``uint8``, or not (H, W), (H, W, 3) or (H, W, 4).
    """
    image = np.asarray(image)
    if image.size == 0:
        raise ImageError(f"the image is empty (shape {image.shape}); pass an (H, W) or (H, W, 3) array")
    if image.dtype != np.uint8:
        raise ImageError(
            f"keypoint detectors take uint8 images, got {image.dtype}; for floats in [0, 1] pass "
            "(np.clip(img, 0, 1) * 255).astype(np.uint8)")
    if image.ndim == 2:
        return np.ascontiguousarray(image)
    if image.ndim == 3 and image.shape[2] in (3, 4):
        code = cv2.COLOR_RGB2GRAY if image.shape[2] == 3 else cv2.COLOR_RGBA2GRAY
        return cv2.cvtColor(np.ascontiguousarray(image), code)
    raise ImageError(f"expected an image of shape (H, W), (H, W, 3) or (H, W, 4), got {image.shape}")


_DETECTORS = threading.local()


def _make_detector(method: str, params: dict):
    """The OpenCV detector for these parameters, built once per thread: a fresh ORB allocates
    its pyramid buffers on its first call (measured: 7.2 against 6.9 ms on the domino's crop),
    and the detectors hold no state between calls that changes their output."""
    cache = getattr(_DETECTORS, "cache", None)
    if cache is None:
        cache = _DETECTORS.cache = {}
    key = (method, tuple(sorted(params.items())))
    if key not in cache:
        if len(cache) >= 16:  # a notebook sweeping sliders: keep the newest few
            cache.pop(next(iter(cache)))
        cache[key] = cv2.ORB_create(**params) if method == "orb" else cv2.SIFT_create(**params)
    return cache[key]


def detect(image: np.ndarray, method: str = "orb", mask: np.ndarray | None = None,
           **params) -> Features:
    """Detect keypoints and compute their descriptors (thesis 3.7.1).

    Parameters
    ----------
    image : ndarray of shape (H, W), (H, W, 3) or (H, W, 4), uint8
        Grey, RGB or RGBA image.
    method : {"orb", "sift"}
        ORB (FAST corners + rotated BRIEF, binary descriptors) or SIFT (difference of Gaussians,
        128 gradient histogram bins).
    mask : ndarray of shape (H, W), bool or uint8, optional
        Detect only where it is True / non-zero, e.g. ``foreground_from_depth(...).mask``.
    **params
        Detector parameters overriding :data:`ORB_DEFAULTS` (nfeatures, scaleFactor, nlevels,
        edgeThreshold, firstLevel, WTA_K, scoreType, patchSize, fastThreshold) or
        :data:`SIFT_DEFAULTS` (nfeatures, nOctaveLayers, contrastThreshold, edgeThreshold, sigma).
        :data:`THESIS_ORB` is the thesis's setting.

    Returns
    -------
    Features
        Falsy, with a ``message``, when the image is blank, the mask is empty or no corner passes.

    Raises
    ------
    ImageError
        Empty image, wrong dtype or shape, or a mask of another shape.
    TypeError
        An unknown detector parameter.

    Examples
    --------
    >>> img = textured_image(256, 256, seed=1)
    >>> f = detect(img, nfeatures=500)
    >>> len(f) > 100, f.descriptors.dtype, f.descriptors.shape[1]
    (True, dtype('uint8'), 32)
    >>> bool(detect(np.full((64, 64), 128, np.uint8)))
    False
    """
    if method not in DEFAULTS:
        raise ValueError(f"method must be 'orb' or 'sift', got {method!r}")
    unknown = set(params) - set(DEFAULTS[method])
    if unknown:
        raise TypeError(f"unknown {method} parameter(s) {sorted(unknown)}; "
                        f"known: {sorted(DEFAULTS[method])}")
    used = {**DEFAULTS[method], **params}
    gray = to_gray(image)
    shape = gray.shape
    cv_mask = None
    if mask is not None:
        mask = np.asarray(mask)
        if mask.shape != shape:
            raise ImageError(f"mask shape {mask.shape} differs from image shape {shape}")
        if not mask.any():
            return _empty(method, used, shape, 0.0, "the detection mask is empty: nothing to search")
        cv_mask = (mask != 0).astype(np.uint8) * 255
    if gray.min() == gray.max():
        return _empty(method, used, shape, 0.0,
                      f"the image is blank (constant intensity {int(gray.min())}): no corners to find; "
                      "check that the camera sees the object")

    start = time.perf_counter()
    kps, desc = _make_detector(method, used).detectAndCompute(gray, cv_mask)
    seconds = time.perf_counter() - start
    if not kps or desc is None:
        return _empty(method, used, shape, seconds,
                      "no keypoints found: the image has no texture the detector accepts; "
                      "lower fastThreshold (ORB) or contrastThreshold (SIFT)")

    pts = cv2.KeyPoint.convert(kps).astype(np.float64)
    attrs = np.array([(k.size, k.angle, k.response, k.octave) for k in kps], dtype=np.float64)
    return Features(uv=pts + 0.5,  # OpenCV centres pixels on integers; ours sit at +0.5
                    descriptors=desc, size=attrs[:, 0], angle=attrs[:, 1], response=attrs[:, 2],
                    octave=attrs[:, 3].astype(int), method=method, params=used, image_shape=shape,
                    seconds=seconds)


def textured_image(height: int = 512, width: int = 512, seed: int = 0) -> np.ndarray:
    """A random, richly textured RGB test image: blurred noise, rectangles, circles and text.

    Meant for tutorials and tests of detection and matching (warp it with ``cv2.warpAffine`` to
    make a second view with known motion).

    Returns
    -------
    image : ndarray of shape (H, W, 3), uint8
    """
    rng = np.random.default_rng(seed)
    noise = rng.integers(0, 256, size=(height // 8 + 1, width // 8 + 1, 3)).astype(np.uint8)
    img = cv2.resize(noise, (width, height), interpolation=cv2.INTER_CUBIC)
    img = cv2.GaussianBlur(img, (0, 0), 2.0)
    area = height * width
    for _ in range(max(8, area // 4000)):
        x0, y0 = int(rng.integers(0, width)), int(rng.integers(0, height))
        colour = tuple(int(c) for c in rng.integers(0, 256, 3))
        if rng.random() < 0.5:
            x1, y1 = x0 + int(rng.integers(5, width // 6 + 6)), y0 + int(rng.integers(5, height // 6 + 6))
            cv2.rectangle(img, (x0, y0), (x1, y1), colour, -1 if rng.random() < 0.5 else 2)
        else:
            cv2.circle(img, (x0, y0), int(rng.integers(3, min(height, width) // 12 + 4)), colour, -1)
    for _ in range(max(3, area // 20000)):
        x0, y0 = int(rng.integers(0, width)), int(rng.integers(10, height))
        text = "".join(chr(c) for c in rng.integers(65, 91, 4))
        colour = tuple(int(c) for c in rng.integers(0, 256, 3))
        cv2.putText(img, text, (x0, y0), cv2.FONT_HERSHEY_SIMPLEX, 0.4 + rng.random(), colour, 2)
    return img
