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

Your own object: :func:`register_object` names a URDF (one of ``pybullet_data``'s, such as the
duck's ``duck_vhacd.urdf``, or a file of your own), its scale, mass and the turn that stands it
upright; trials, suites and :class:`litebot.sim.World` then place it by name as they place the
five. :func:`litebot.sim.tasks.register_task` gives it a task. A name LiteBot ships (an object,
the tray, a task or a clutter name such as ``duck``) is refused, so the shipped scenes never
change.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np
import pybullet as p

from ..rotations import euler_xyz_to_quat, quat_multiply
from ..scenes import ObjectSpec, SceneError, is_clutter, load_plugins, register_object_name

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


@dataclass(frozen=True)
class RegisteredObject:
    """An object of your own (:func:`register_object`): how to load it.

    Attributes
    ----------
    name : str
    urdf : str
        A ``pybullet_data`` file name or a path to a URDF.
    scale : float
        PyBullet's ``globalScaling`` of the whole file.
    mass_kg : float or None
        The mass set after loading (None: the file's; a 0 there makes the body static).
    upright_euler : tuple of 3 floats
        Euler xyz (radians) turning the file's frame so that the object stands as it should
        when a trial gives it ``euler`` (0, 0, yaw): the body's orientation is the trial's
        turn times this one.
    rgba : tuple of 4 floats or None
        A colour for the whole body (None: the file's).
    """

    name: str
    urdf: str
    scale: float = 1.0
    mass_kg: Optional[float] = None
    upright_euler: tuple = (0.0, 0.0, 0.0)
    rgba: Optional[tuple] = None


_REGISTERED: Dict[str, RegisteredObject] = {}


def register_object(name: str, urdf: str, scale: float = 1.0, mass_kg: Optional[float] = None,
                    upright_euler: Sequence[float] = (0.0, 0.0, 0.0),
                    rgba: Optional[Sequence[float]] = None) -> RegisteredObject:
    """Teach LiteBot an object it has never seen, so that trials, suites and ``World`` place it.

    Parameters
    ----------
    name : str
        How trials name it; not one LiteBot ships (``lego``... , ``tray``, a task, or clutter
        such as ``duck``: register pybullet_data's duck as e.g. ``toy_duck``). Registering a
        name again replaces it (a notebook cell run twice).
    urdf : str
        A ``pybullet_data`` file (``"duck_vhacd.urdf"``) or a path to a URDF of your own.
    scale : float
        Scales the whole file (PyBullet's ``globalScaling``): the Panda's fingers open 8 cm.
    mass_kg : float, optional
        Its mass, kilograms (the file's when None; a file's 0 means a static body).
    upright_euler : sequence of 3 floats
        Euler xyz in radians that stand the file's frame upright (a mesh modelled y-up, as the
        duck's, needs ``(pi / 2, 0, 0)``); a trial's ``euler`` turns the object from there.
    rgba : sequence of 4 floats, optional
        A colour, red, green, blue, alpha in [0, 1].

    Returns
    -------
    RegisteredObject

    Raises
    ------
    litebot.scenes.SceneError
        For a name LiteBot ships, or a URDF that is no file here nor in ``pybullet_data``.

    Examples
    --------
    >>> duck = register_object("toy_duck", "duck_vhacd.urdf", scale=0.8, mass_kg=0.05,
    ...                        upright_euler=(1.5708, 0.0, 0.0))
    >>> urdf_path("toy_duck")
    'duck_vhacd.urdf'
    """
    import pybullet_data

    if not (Path(urdf).is_file() or (Path(pybullet_data.getDataPath()) / urdf).is_file()):
        raise SceneError(f"object {name!r}: no URDF {urdf!r} here nor in pybullet_data "
                         f"({pybullet_data.getDataPath()})")
    if not scale > 0 or (mass_kg is not None and not mass_kg > 0):
        raise SceneError(f"object {name!r}: scale and mass_kg must be positive, got {scale}, {mass_kg}")
    register_object_name(name)
    urdf = str(Path(urdf).resolve()) if Path(urdf).is_file() else urdf
    obj = RegisteredObject(name, urdf, float(scale), None if mass_kg is None else float(mass_kg),
                           tuple(float(a) for a in upright_euler),
                           None if rgba is None else tuple(float(c) for c in rgba))
    _REGISTERED[name] = obj
    return obj


def registered_object(name: str) -> Optional[RegisteredObject]:
    """The :class:`RegisteredObject` of ``name``, or None for a shipped or unknown name."""
    if name not in _REGISTERED and name not in URDF and not is_clutter(name):
        load_plugins()
    return _REGISTERED.get(name)


def urdf_path(name: str) -> str:
    """The pybullet_data file of an object or clutter name (``random-042`` is
    ``random_urdfs/042/042.urdf``), or a registered object's URDF."""
    if name in URDF:
        return URDF[name]
    if registered_object(name) is not None:
        return _REGISTERED[name].urdf
    if name in CLUTTER_URDF:
        return CLUTTER_URDF[name]
    if is_clutter(name):
        number = name.split("-", 1)[1]
        return f"random_urdfs/{number}/{number}.urdf"
    known = sorted(URDF) + sorted(_REGISTERED) + sorted(CLUTTER_URDF)
    raise KeyError(f"no object {name!r}; known are {known} and random-NNN. An object registered "
                   "in another process (a notebook's cell) is unknown in this one: register it in "
                   "a plugin file and pass it with --plugin FILE (or list it in LITEBOT_PLUGINS)")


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
    own = registered_object(name)
    if own is not None:
        return _load_registered(own, position, quat, client)
    body = p.loadURDF(urdf_path(name), list(position), list(quat),
                      globalScaling=SCALE.get(name, 1.0), physicsClientId=client)
    if name == "ball":
        p.changeVisualShape(body, -1, rgbaColor=BALL_TINT, physicsClientId=client)
    if name in MASS_KG:
        p.changeDynamics(body, -1, mass=MASS_KG[name], physicsClientId=client)
    _fix_inertia(body, client)
    return body


def _load_registered(own: RegisteredObject, position, quat, client: int) -> int:
    """A registered object: the trial's turn times its upright turn, scaled, mass and colour set."""
    quat = quat_multiply(quat, euler_xyz_to_quat(own.upright_euler))
    body = p.loadURDF(own.urdf, list(position), [float(q) for q in quat],
                      globalScaling=own.scale, physicsClientId=client)
    if own.rgba is not None:
        p.changeVisualShape(body, -1, rgbaColor=list(own.rgba), physicsClientId=client)
    if own.mass_kg is not None:
        p.changeDynamics(body, -1, mass=own.mass_kg, physicsClientId=client)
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
