"""The thesis's five objects as ``pybullet_data`` ships them, dropped onto the table, and the
clutter objects that no demonstration knows (:data:`litebot.scenes.CLUTTER_NAMES`).

Meshes and colours are kept as shipped: they are the benchmark the thesis was measured on. Only
the inertia is corrected: the shipped files give a 25 g domino an inertia of 1 kg m^2, which would
make it topple in slow motion; we set the inertia of each body's own collision shape.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import List

import numpy as np
import pybullet as p

from ..rotations import euler_xyz_to_quat
from ..scenes import ObjectSpec, is_clutter

BALL_TINT = [0.0, 1.0, 1.0, 1.0]  # the thesis's code tinted the checker ball cyan
DOMINO_COUNT = 10
DOMINO_SPACING = 1.0 / 25.0  # metres, along the line's own x axis

URDF = {
    "lego": "lego/lego.urdf",
    "mug": "objects/mug.urdf",
    "ball": "sphere_small.urdf",
    "jenga": "jenga/jenga.urdf",
    "domino": "domino/domino.urdf",
}
CLUTTER_URDF = {
    "duck": "duck_vhacd.urdf",
    "teddy": "teddy_vhacd.urdf",
    "cube": "cube_small.urdf",
    "sphere": "sphere_small.urdf",
}


def urdf_path(name: str) -> str:
    """The pybullet_data file of an object or clutter name (``random-042`` is
    ``random_urdfs/042/042.urdf``)."""
    if name in URDF:
        return URDF[name]
    if name in CLUTTER_URDF:
        return CLUTTER_URDF[name]
    if is_clutter(name):
        number = name.split("-", 1)[1]
        return f"random_urdfs/{number}/{number}.urdf"
    raise KeyError(f"no object {name!r}; known are {sorted(URDF) + sorted(CLUTTER_URDF)} and random-NNN")


@dataclass
class SceneObject:
    """A placed object: its spec and the PyBullet bodies that make it (ten for the domino line)."""

    spec: ObjectSpec
    bodies: List[int]
    role: str = "object"  # or "distractor", "clutter"

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def body(self) -> int:
        """The main body (the first domino of a line)."""
        return self.bodies[0]


def _box_inertia(mass, size):
    x, y, z = size
    return [mass / 12.0 * (y * y + z * z), mass / 12.0 * (x * x + z * z), mass / 12.0 * (x * x + y * y)]


def _fix_inertia(body: int, client: int) -> None:
    mass = p.getDynamicsInfo(body, -1, physicsClientId=client)[0]
    shape = p.getCollisionShapeData(body, -1, physicsClientId=client)[0]
    geom, dims = shape[2], shape[3]
    if geom == p.GEOM_BOX:
        inertia = _box_inertia(mass, dims)
    elif geom == p.GEOM_SPHERE:
        inertia = [0.4 * mass * dims[0] ** 2] * 3
    else:  # a mesh (the mug): use its bounding box
        lo, hi = p.getAABB(body, -1, physicsClientId=client)
        inertia = _box_inertia(mass, np.subtract(hi, lo))
    p.changeDynamics(body, -1, localInertiaDiagonal=inertia, physicsClientId=client)


def _load(name: str, position, quat, client: int) -> int:
    body = p.loadURDF(urdf_path(name), list(position), list(quat), physicsClientId=client)
    if name == "ball":
        p.changeVisualShape(body, -1, rgbaColor=BALL_TINT, physicsClientId=client)
    _fix_inertia(body, client)
    return body


def place(spec: ObjectSpec, client: int, role: str = "object") -> SceneObject:
    """Load an object at its drop pose (it settles when the world steps)."""
    quat = euler_xyz_to_quat(spec.euler)
    if spec.name != "domino":
        return SceneObject(spec, [_load(spec.name, spec.position, quat, client)], role)
    R = np.array(p.getMatrixFromQuaternion(list(quat))).reshape(3, 3)
    bodies = []
    for i in range(DOMINO_COUNT):
        position = np.asarray(spec.position) + R[:, 0] * DOMINO_SPACING * i
        bodies.append(_load("domino", position, quat, client))
    return SceneObject(spec, bodies, role)
