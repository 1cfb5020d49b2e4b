"""Exact demo-to-live correspondences from the simulator, for the noise study of thesis 4.1.

The thesis marked 4-22 keypoints by hand in each demonstration and live image (Table 4.1,
Appendix B) and blamed most of its zero-noise error on that marking (4.1.1). Here the simulator
knows the truth, so the correspondences are exact:

1. pixels of the object in the demonstration view (its segmentation) are sampled and lifted with
   the demonstration depth to world points ``p_demo_W``;
2. each point is carried by its body's true motion ``X_WO_live X_WO_demo^-1`` to ``p_live_W``;
3. ``p_live_W`` is projected into the live view, and kept only where it is visible there: inside
   the image, on the same body in the live segmentation, and at the depth the live camera sees
   there (within ``depth_tol_m``), i.e. not hidden behind another surface.

Both scenes are seen from the demonstration's start pose, as LiteBot takes its live image (3.9).
This module reads ground truth (object poses, segmentation): it belongs to the simulator side and
only the evaluation and the noise study use it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from typing import Dict, Optional, Sequence

import numpy as np

from ..camera import pixel_centres, pixels_to_world, project_points, sample_depth
from ..robot import Observation
from ..scenes import OBJECT_NAMES, parse_trial

#: Demonstration and live object poses of thesis Table 4.1 as (x, y, yaw): metres, radians.
#: For the domino line the pose is the first domino's; the others follow along the line's x.
TABLE_4_1 = {
    "lego": {"demo": (0.6, 0.0, 0.0), "live": (0.5, 0.05, np.pi / 3)},
    "mug": {"demo": (0.5, -0.05, 0.0), "live": (0.5, 0.0, -np.pi / 6)},
    "ball": {"demo": (0.6, 0.0, np.pi / 3), "live": (0.5, 0.07, np.pi / 3)},
    "jenga": {"demo": (0.41, -0.1, np.pi / 2), "live": (0.5, 0.0, np.pi / 3)},
    "domino": {"demo": (0.5, 0.0, 0.0), "live": (0.55, 0.07, -np.pi / 4)},
}

#: Number of keypoints the thesis marked by hand per object (Table 4.1).
THESIS_KEYPOINTS = {"lego": 4, "mug": 16, "ball": 7, "jenga": 22, "domino": 10}

DROP_Z = {"domino": 0.455}  # metres; every other object drops from 0.45


def drop_z(name: str) -> float:
    return DROP_Z.get(name, 0.45)


def table_trial(name: str, scene: str):
    """The :class:`litebot.scenes.Trial` of Table 4.1 for ``name`` and ``scene`` ("demo"/"live")."""
    if name not in TABLE_4_1:
        raise KeyError(f"no Table 4.1 entry for {name!r}; known objects are {list(TABLE_4_1)}")
    if scene not in ("demo", "live"):
        raise ValueError(f"scene must be 'demo' or 'live', got {scene!r}")
    x, y, yaw = TABLE_4_1[name][scene]
    return parse_trial({"id": f"{name}-{scene}", "task": name,
                        "objects": [{"name": name, "position": [x, y, drop_z(name)],
                                     "euler": [0.0, 0.0, float(yaw)]}]})


def view_pose(demo_xy) -> np.ndarray:
    """The demonstration's start pose X_WE: looking down with the camera axis through the demo
    object, as high as the arm reaches there (``min(0.65, 0.9 - 0.5 x)`` metres)."""
    from .world import start_pose

    x = float(demo_xy[0])
    return start_pose(demo_xy, height=min(0.65, 0.9 - 0.5 * x))


@dataclass(frozen=True)
class Correspondences:
    """Exact matches between a demonstration and a live capture of one object.

    Attributes
    ----------
    name : str
        The object.
    uv_demo, uv_live : ndarray of shape (N, 2)
        Continuous pixel coordinates in each image (centres at +0.5); ``uv_demo`` are pixel
        centres, ``uv_live`` where the moved points project.
    p_demo_W, p_live_W : ndarray of shape (N, 3)
        The same surface points in the world, metres, before and after the true motion.
    body : ndarray of int, shape (N,)
        Index of the body (into the object's ``bodies``: 0-9 for the domino line) of each point.
    R : ndarray of shape (3, 3)
        True rotation from the demonstration to the live object, ``R_WO_live R_WO_demo^T``.
    t : ndarray of shape (3,)
        True translation in the thesis's convention (Algorithm 1 line 11, rotation about the
        points' own centroid): ``mean(p_live_W) - mean(p_demo_W)``. Compare it with the ``t`` of
        ``modified_kabsch_umeyama(P=p_live_W, Q=p_demo_W)``, LiteBot's argument order (3.8).
    X_live_demo : ndarray of shape (4, 4)
        The true motion as a transform about the world origin, ``X_WO_live X_WO_demo^-1`` (of the
        first body); ``p_live_W = X_live_demo p_demo_W`` (for the domino line up to how
        differently the dominoes settled).
    demo, live : litebot.robot.Observation
        The two captures, from the same camera pose.
    n_candidates : int
        Demonstration pixels tried before visibility in the live view was checked.
    demo_bodies, live_bodies : tuple of int
        The object's body ids in each capture's segmentation (ten for the domino line).
    """

    name: str
    uv_demo: np.ndarray
    uv_live: np.ndarray
    p_demo_W: np.ndarray
    p_live_W: np.ndarray
    body: np.ndarray
    R: np.ndarray
    t: np.ndarray
    X_live_demo: np.ndarray
    demo: Observation
    live: Observation
    n_candidates: int
    demo_bodies: tuple = ()
    live_bodies: tuple = ()

    @property
    def count(self) -> int:
        """Number of correspondences N."""
        return len(self.uv_demo)

    def __len__(self) -> int:
        return self.count

    def subset(self, index) -> "Correspondences":
        """The correspondences at ``index`` (indices or a mask), with ``t`` recomputed for them:
        the centroid difference depends on which points are used."""
        index = np.asarray(index)
        p_live, p_demo = self.p_live_W[index], self.p_demo_W[index]
        return replace(self, uv_demo=self.uv_demo[index], uv_live=self.uv_live[index],
                       p_demo_W=p_demo, p_live_W=p_live, body=self.body[index],
                       t=p_live.mean(axis=0) - p_demo.mean(axis=0))


def match_exactly(name: str, demo: Observation, live: Observation, demo_bodies: Sequence[int],
                  live_bodies: Sequence[int], motions: Sequence[np.ndarray], n: int = 200,
                  sampling: str = "random", rng=0, depth_tol_m: float = 0.003,
                  ) -> Correspondences:
    """Exact correspondences from two captures and the true motion of each body (no pybullet).

    Parameters
    ----------
    name : str
        The object, for the record.
    demo, live : Observation
        Captures with segmentation (simulator only) of the demonstration and the live scene.
    demo_bodies, live_bodies : sequence of int
        Body ids of the object in each world (the same order; ten for the domino line).
    motions : sequence of ndarray of shape (4, 4)
        ``X_WO_live X_WO_demo^-1`` of each body.
    n : int
        Number of correspondences wanted; fewer come back when fewer are visible.
    sampling : {"random", "grid"}
        Random pixels of the object's mask, or a regular lattice over it.
    rng : int or numpy.random.Generator
        Seed for ``"random"``.
    depth_tol_m : float
        How far the live depth under the projected point may differ from the point's own depth
        before it counts as occluded, metres.

    Returns
    -------
    Correspondences
    """
    if demo.segmentation is None or live.segmentation is None:
        raise ValueError("exact correspondences need segmentation images (a simulator capture)")
    if sampling not in ("random", "grid"):
        raise ValueError(f"sampling must be 'random' or 'grid', got {sampling!r}")
    if not (len(demo_bodies) == len(live_bodies) == len(motions)):
        raise ValueError("demo_bodies, live_bodies and motions must have one entry per body")
    rng = np.random.default_rng(rng)
    seg = demo.segmentation
    which = np.full(seg.shape, -1)
    for i, body in enumerate(demo_bodies):
        which[seg == body] = i
    rows, cols = np.nonzero(which >= 0)
    if sampling == "grid":
        # a lattice with about 3n nodes on the mask leaves room for the ones hidden in the live view
        stride = max(1, int(np.sqrt(len(rows) / max(3 * n, 1))))
        keep = (rows % stride == 0) & (cols % stride == 0)
        rows, cols = rows[keep], cols[keep]
        order = rng.permutation(len(rows))  # so that taking the first n spreads over the mask
    else:
        order = rng.permutation(len(rows))
    rows, cols = rows[order], cols[order]
    uv_demo = pixel_centres(*seg.shape)[rows, cols]
    body = which[rows, cols]
    p_demo = pixels_to_world(uv_demo, demo.depth[rows, cols], demo.K, demo.X_WC)
    X = np.stack([np.asarray(motions[b], float) for b in body]) if len(body) else np.zeros((0, 4, 4))
    p_live = np.einsum("nij,nj->ni", X[:, :3, :3], p_demo) + X[:, :3, 3]
    uv_live, z = project_points(p_live, live.K, live.X_WC)
    z_seen, inside = sample_depth(live.depth, uv_live, live.far)
    visible = inside & (z > 0) & (np.abs(z_seen - z) < depth_tol_m)
    h, w = live.segmentation.shape
    c = np.clip(np.floor(uv_live[:, 0]).astype(int), 0, w - 1)
    r = np.clip(np.floor(uv_live[:, 1]).astype(int), 0, h - 1)
    visible &= live.segmentation[r, c] == np.asarray(live_bodies)[np.maximum(body, 0)]
    idx = np.flatnonzero(visible)[:n]
    X0 = np.asarray(motions[0], float)
    p_live, p_demo = p_live[idx], p_demo[idx]
    t = p_live.mean(axis=0) - p_demo.mean(axis=0) if len(idx) else np.zeros(3)
    return Correspondences(name, uv_demo[idx], uv_live[idx], p_demo, p_live, body[idx],
                           X0[:3, :3].copy(), t, X0, demo, live, len(rows),
                           tuple(int(b) for b in demo_bodies), tuple(int(b) for b in live_bodies))


@dataclass(frozen=True)
class ScenePair:
    """The two captures of one object of Table 4.1 and what the simulator knows about them."""

    name: str
    demo: Observation
    live: Observation
    demo_bodies: tuple
    live_bodies: tuple
    X_WO_demo: tuple
    X_WO_live: tuple

    @property
    def motions(self) -> list:
        """``X_WO_live X_WO_demo^-1`` of each body, ndarrays of shape (4, 4)."""
        return [Xl @ np.linalg.inv(Xd) for Xd, Xl in zip(self.X_WO_demo, self.X_WO_live)]


def capture_pair(name: str, image_size=256, renderer: str = "auto") -> ScenePair:
    """Build the demonstration and live scenes of Table 4.1 for ``name`` and capture both from the
    demonstration's start pose (:func:`view_pose`)."""
    from .world import World

    demo_xy = TABLE_4_1[name]["demo"][:2]
    X_WE = view_pose(demo_xy)
    out = {}
    for scene in ("demo", "live"):
        with World.from_trial(table_trial(name, scene), image_size=image_size,
                              renderer=renderer) as world:
            world.move_to(X_WE, teleport=True)
            bodies = tuple(world.objects[name].bodies)
            out[scene] = (world.capture(), bodies,
                          tuple(world.object_pose(name, i) for i in range(len(bodies))))
    return ScenePair(name, out["demo"][0], out["live"][0], out["demo"][1], out["live"][1],
                     out["demo"][2], out["live"][2])


def ground_truth(name: str, n: int = 200, image_size=256, renderer: str = "auto",
                 sampling: str = "random", rng=0, depth_tol_m: float = 0.003,
                 pair: Optional[ScenePair] = None) -> Correspondences:
    """Exact correspondences for one object of Table 4.1 (captures included).

    Parameters
    ----------
    name : str
        One of ``"lego", "mug", "ball", "jenga", "domino"``.
    n : int
        Number of correspondences wanted (the thesis marked 4-22 by hand).
    image_size : int or (int, int)
        Wrist camera size in pixels (1024 in the thesis).
    renderer : {"auto", "egl", "tiny"}
    sampling, rng, depth_tol_m
        See :func:`match_exactly`.
    pair : ScenePair, optional
        Reuse captures from :func:`capture_pair` instead of building the scenes again.

    Examples
    --------
    >>> gt = ground_truth("mug", n=50, image_size=128)   # doctest: +SKIP
    >>> gt.count, gt.R.round(3)                           # doctest: +SKIP
    """
    if pair is None:
        pair = capture_pair(name, image_size=image_size, renderer=renderer)
    return match_exactly(name, pair.demo, pair.live, pair.demo_bodies, pair.live_bodies,
                         pair.motions, n=n, sampling=sampling, rng=rng, depth_tol_m=depth_tol_m)


def ground_truth_all(names: Sequence[str] = OBJECT_NAMES, **kwargs) -> Dict[str, Correspondences]:
    """:func:`ground_truth` for each object, keyed by name."""
    return {name: ground_truth(name, **kwargs) for name in names}


@dataclass(frozen=True)
class TrialCapture:
    """A trial's live capture taken from its demonstration's start pose, and the object's true
    motion (:func:`capture_trial`): what an estimate of that capture should find.

    Attributes
    ----------
    trial_id : str
    live : Observation
        The wrist camera's capture at the demonstration's context pose ``X_WE``, at the
        demonstration context's image size.
    X_WO_demo, X_WO_live : ndarray of shape (4, 4)
        The object's true pose in the demonstration's scene (as it settled when recorded) and in
        the trial's, world frame, metres.
    """

    trial_id: str
    live: Observation
    X_WO_demo: np.ndarray
    X_WO_live: np.ndarray

    @property
    def X_motion(self) -> np.ndarray:
        """The true motion ``X_WO_live X_WO_demo^-1``, shape (4, 4): what
        :func:`litebot.estimate.estimate_motion` estimates."""
        return self.X_WO_live @ np.linalg.inv(self.X_WO_demo)

    @property
    def p_WO_demo(self) -> np.ndarray:
        """The demonstration object's origin, shape (3,), metres (where a motion is read)."""
        return self.X_WO_demo[:3, 3].copy()


def _scene_key(trial: dict) -> str:
    return json.dumps(trial, sort_keys=True)


_DEMO_POSES: Dict[tuple, np.ndarray] = {}


def demo_object_pose(demo, name: Optional[str] = None) -> np.ndarray:
    """True pose ``X_WO`` (4, 4) of the object ``name`` (the task's first, by default) in the
    scene ``demo`` was recorded in (its ``meta.extra["trial"]``), built once per scene and
    object in this process and remembered.

    Raises
    ------
    KeyError
        For a demonstration whose meta records no scene (``litebot record`` writes it).
    """
    from ..scenes import task_objects
    from .world import World

    scene = demo.meta.extra.get("trial") if demo.meta.extra else None
    if scene is None:
        raise KeyError(f"demonstration {demo.name!r} records no scene in meta.extra['trial']; "
                       "record it again with litebot record (or data/record_demos.py)")
    name = name or task_objects(demo.task)[0]
    key = (_scene_key(scene), name)
    if key not in _DEMO_POSES:
        with World.from_trial(parse_trial(scene), image_size=16, renderer="tiny") as world:
            _DEMO_POSES[key] = world.object_pose(name)
    return _DEMO_POSES[key].copy()


def capture_trial(trial, demo, renderer: str = "auto") -> TrialCapture:
    """The wrist capture of ``trial``'s scene from ``demo``'s context pose, with the true motion
    of the task's (first) object from the demonstration's scene to the trial's.

    This is the capture LiteBot's first alignment iteration sees when it starts where the
    demonstration did (thesis 3.9), taken without moving the arm (``teleport``) since only the
    view matters. Notebook 07 estimates on such captures and compares with the truth.

    Parameters
    ----------
    trial : litebot.scenes.Trial
    demo : litebot.demo.Demo
        The trial's demonstration (its context gives the pose and the image size).
    renderer : str
        As :class:`~litebot.sim.world.World`'s.

    Returns
    -------
    TrialCapture
    """
    from ..scenes import task_objects
    from .world import World

    name = task_objects(trial.task)[0]
    X_WO_demo = demo_object_pose(demo, name)
    with World.from_trial(trial, image_size=demo.context.rgb.shape[0], renderer=renderer) as world:
        world.move_to(demo.context.X_WE, teleport=True)
        live = world.capture()
        X_WO_live = world.object_pose(name)
    return TrialCapture(trial.id, live, X_WO_demo, X_WO_live)
