"""The thesis's five objects as ``pybullet_data`` ships them, dropped onto the table, the tray the
two-object tasks put things into (thesis 5.1), and the clutter objects that no demonstration
knows (:data:`litebot.scenes.CLUTTER_NAMES`).

Meshes and colours are kept as shipped: they are the benchmark the thesis was measured on. Only
the inertia is corrected: the shipped files give a 25 g domino an inertia of 1 kg m^2, which would
make it topple in slow motion; we set the inertia of each body's own collision shape.

The tray is one more of the simulator's built-in objects (thesis 5.5: the test suite is limited by
the objects the package ships), ``tray/traybox.urdf`` made to fit the scene (:data:`TRAY_SCALE`,
:data:`TRAY_MASS_KG`): as shipped it is 60 x 60 cm, far wider than the 32 cm strip of table the
arm reaches pointing down (x from 0.3 to about 0.62 m), and it has no mass, which PyBullet reads
as static: dropped at 0.45 m it would hang in the air where it was dropped and never move when
pushed.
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
    "tray": "tray/traybox.urdf",
}
#: The tray at 0.3 of its size: 18 x 18 cm outside, a 12.6 cm square floor, its rim 3.8 cm up. It
#: stands beside a pick object, both within the view of a wrist camera 25 cm above the table (29 cm
#: across), and holds the 6 cm ball below its rim (ball centre 3.5 cm up).
TRAY_SCALE = 0.3
#: A plastic tray's mass (the file's 0 makes it static); heavier than the 0.1 kg lego and ball
#: that are put in it, so they do not shove it when they land.
TRAY_MASS_KG = 0.3
SCALE = {"tray": TRAY_SCALE}
MASS_KG = {"tray": TRAY_MASS_KG}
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


@dataclass(frozen=True)
class TrayGeometry:
    """The tray's inside, in its own frame (origin at the centre of its floor plate, z up), metres.

    Attributes
    ----------
    floor_z : float
        Height of the floor's top face.
    inner_half_m : float
        Half the side of the square floor, between the walls' inner faces at floor level.
    rim_z : float
        Height of the walls' inner top edges.
    outer_half_m : float
        Half the side of the tray seen from above (the walls flare out).
    """

    floor_z: float
    inner_half_m: float
    rim_z: float
    outer_half_m: float


def tray_geometry(scale: float = TRAY_SCALE) -> TrayGeometry:
    """The tray's inside at ``scale``, from ``traybox.urdf``'s boxes.

    The file's floor is a 60 x 60 x 2 cm box centred 0.5 cm up; each wall a 2 x 60 x 15 cm box
    centred 25 cm out and 5.9 cm up, leaning outwards by 0.5755 rad. A wall's inner face is its
    centre moved 1 cm inwards along the wall's thickness, ``(cos a, 0, -sin a)``, and ``t`` along
    its height, ``(sin a, 0, cos a)``: it meets the floor's top at 21.0 cm out and ends 12.7 cm up.

    Examples
    --------
    >>> g = tray_geometry(1.0)
    >>> round(g.floor_z, 3), round(g.inner_half_m, 3), round(g.rim_z, 3), round(g.outer_half_m, 3)
    (0.015, 0.21, 0.127, 0.299)
    """
    lean, half_thick, half_high, out, up = 0.575469961, 0.01, 0.075, 0.25, 0.059
    c, s = float(np.cos(lean)), float(np.sin(lean))
    floor_z = 0.005 + 0.01
    t_floor = (floor_z - (up + half_thick * s)) / c  # where the inner face meets the floor
    inner = out - half_thick * c + t_floor * s
    rim = up + half_thick * s + half_high * c
    outer = out + half_thick * c + half_high * s
    return TrayGeometry(scale * floor_z, scale * inner, scale * rim, scale * outer)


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
    body = p.loadURDF(urdf_path(name), list(position), list(quat),
                      globalScaling=SCALE.get(name, 1.0), physicsClientId=client)
    if name == "ball":
        p.changeVisualShape(body, -1, rgbaColor=BALL_TINT, physicsClientId=client)
    if name in MASS_KG:
        p.changeDynamics(body, -1, mass=MASS_KG[name], physicsClientId=client)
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
