"""A simulated sim-to-real gap (thesis 5.5): a robot whose camera is not quite where it says.

The thesis names what a real arm adds and simulation lacks: camera calibration errors, sensor
noise and lighting changes (5.5). :class:`PerturbedRobot` wraps a :class:`~litebot.sim.World`
and implements the same robot protocol, with three of those knobs:

- **mounting jitter**: the true wrist camera sits ``X_CC'`` away from its nominal mount (a few
  millimetres, a few tenths of a degree, drawn once per trial); images are rendered from the true
  pose ``X_WC X_CC'`` while each observation reports the nominal ``X_WC`` and its view matrix,
  as a badly calibrated real camera would;
- **RGB noise**: Gaussian, ``sigma`` in grey levels (0-255), clipped to uint8;
- **depth noise**: Gaussian, ``sigma`` in metres, on pixels that see something (not background).

Lighting is the world's own knob (``World(light_direction=...)``). Everything is drawn from one
generator seeded per trial, so a trial perturbs the same way in any process.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, replace
from typing import Optional, Tuple

import numpy as np

from ..robot import Observation


@dataclass(frozen=True)
class Perturbation:
    """The sim-to-real knobs of one sweep; all zero is the plain simulator.

    Attributes
    ----------
    rgb_noise : float
        Standard deviation of the RGB noise, grey levels.
    depth_noise : float
        Standard deviation of the depth noise, metres.
    light : tuple of 3 floats or None
        Direction towards the light (``World(light_direction=...)``); None keeps PyBullet's.
    mount_mm : float
        Size of the camera's displacement from its nominal mount, millimetres.
    mount_deg : float
        Angle of its rotation off the nominal mount, degrees.
    seed : int
        Base seed; each trial mixes in its id (:meth:`rng`).
    """

    rgb_noise: float = 0.0
    depth_noise: float = 0.0
    light: Optional[Tuple[float, float, float]] = None
    mount_mm: float = 0.0
    mount_deg: float = 0.0
    seed: int = 0

    def __post_init__(self):
        for name in ("rgb_noise", "depth_noise", "mount_mm", "mount_deg"):
            if not np.isfinite(getattr(self, name)) or getattr(self, name) < 0:
                raise ValueError(f"{name} must be a finite number >= 0, got {getattr(self, name)!r}")
        if self.light is not None and (len(self.light) != 3 or not np.linalg.norm(self.light) > 0):
            raise ValueError(f"light must be a non-zero direction of 3 numbers, got {self.light!r}")

    @property
    def touches_camera(self) -> bool:
        """Whether captures need the wrapper (noise or jitter); lighting needs only the world."""
        return bool(self.rgb_noise or self.depth_noise or self.mount_mm or self.mount_deg)

    def rng(self, trial_id: str) -> np.random.Generator:
        """The generator of one trial: the same for the same seed and id, in any process."""
        return np.random.default_rng([self.seed, zlib.crc32(trial_id.encode())])

    def to_json(self) -> dict:
        return {"rgb_noise": self.rgb_noise, "depth_noise_m": self.depth_noise,
                "light_direction": None if self.light is None else list(self.light),
                "mount_jitter_mm": self.mount_mm, "mount_jitter_deg": self.mount_deg, "seed": self.seed}


def _unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def mount_offset(mm: float, deg: float, rng: np.random.Generator) -> np.ndarray:
    """A rigid displacement X_CC' of exactly ``mm`` millimetres and ``deg`` degrees, in random
    directions (a random translation direction and a random rotation axis), shape (4, 4)."""
    k, angle = _unit(rng), np.radians(deg)
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    X = np.eye(4)
    X[:3, :3] = np.eye(3) + np.sin(angle) * Kx + (1 - np.cos(angle)) * Kx @ Kx  # Rodrigues
    X[:3, 3] = _unit(rng) * mm / 1000.0
    return X


def add_noise(obs: Observation, rgb_sigma: float, depth_sigma: float,
              rng: np.random.Generator) -> Observation:
    """The observation with Gaussian noise on its RGB (grey levels) and its depth (metres);
    background depth (at ``far``) stays background."""
    rgb, depth = obs.rgb, obs.depth
    if rgb_sigma:
        rgb = np.clip(rgb + rng.normal(0.0, rgb_sigma, rgb.shape), 0, 255).astype(np.uint8)
    if depth_sigma:
        seen = (depth > 0) & (depth < obs.far * 0.999)  # (0: outside a capture's window)
        depth = depth.copy()
        depth[seen] += rng.normal(0.0, depth_sigma, int(seen.sum())).astype(depth.dtype)
    return replace(obs, rgb=rgb, depth=depth)


class PerturbedRobot:
    """A :class:`~litebot.sim.World` seen through a miscalibrated, noisy camera.

    Implements the robot protocol of :mod:`litebot.robot`: ``capture`` renders from the true
    (displaced) camera pose but reports the nominal one, then adds noise; the other methods are
    the world's. The world is reachable as :attr:`world` for evaluation's ground truth.

    Parameters
    ----------
    world : World
    perturbation : Perturbation
    trial_id : str
        Seeds the jitter and the noise (:meth:`Perturbation.rng`).
    """

    def __init__(self, world, perturbation: Perturbation, trial_id: str):
        self.world = world
        self.perturbation = perturbation
        self._rng = perturbation.rng(trial_id)
        self.X_CC = mount_offset(perturbation.mount_mm, perturbation.mount_deg, self._rng)

    def capture(self, window: Optional[tuple] = None) -> Observation:
        nominal = self.world.camera_pose()
        obs = self.world.render(nominal @ self.X_CC, self.world.camera, X_WE=self.world.ee_pose(),
                                window=window)
        from ..camera import view_matrix_from_pose
        obs = replace(obs, X_WC=nominal, view=view_matrix_from_pose(nominal))
        return add_noise(obs, self.perturbation.rgb_noise, self.perturbation.depth_noise, self._rng)

    def ee_pose(self) -> np.ndarray:
        return self.world.ee_pose()

    def move_to(self, X_WE: np.ndarray, steps: Optional[int] = None) -> None:
        self.world.move_to(X_WE, steps=steps)

    def check_reach(self, X_WE: np.ndarray, q_start=None):
        """The world's reachability query (:meth:`World.check_reach`): the arm is the world's."""
        return self.world.check_reach(X_WE, q_start=q_start)

    def open_gripper(self) -> None:
        self.world.open_gripper()

    def close_gripper(self) -> None:
        self.world.close_gripper()

    def __getattr__(self, name):
        # anything else a caller asks of a robot (gripper_closed, camera, ...) is the world's
        return getattr(self.__dict__["world"], name)
