"""Variants of ``pybullet_data``'s URDFs, written once to a cache folder keyed by the source's hash
and place.

The wrist camera looks down and away from the arm, and never sees most of it: measured at 512 px
with PyBullet's link-index segmentation, from 500 random poses over the table (400 looking
straight down, 100 tilted 5 degrees; camera axis through x in 0.3-0.8 m, y in +-0.35 m, the end
effector 0.45-0.8 m high, any yaw) and from the 2,280 poses the pipeline goes to on ``data/suites/thesis.json``,
``thesis50.json`` and the fresh suites of seeds 7101 and 7102 (each trial's demonstration,
context and keyframes, moved by its object's planar motion), the only arm links ever in view
are ``panda_link0`` to ``panda_link2``, the base and shoulder, in the corner of views near the
robot (36 of the 500 random poses, 3 of the 2,280, up to 780 pixels). ``panda_link3`` to
``panda_link7`` never were; their visual meshes are ~69,000 of the arm's ~102,000 triangles
(``meshes/visual/link3.obj`` to ``link6.obj``; ``link7`` draws its 200-triangle collision mesh).
Views tilted 20-30 degrees towards the robot do see ``panda_link3`` and ``panda_link4``: the
pipeline's alignment is planar by default (``AlignConfig.planar``), so it never tilts the hand.

:func:`wrist_panda_urdf` writes a copy of ``franka_panda/panda.urdf`` whose links
:data:`HIDDEN_LINKS` draw nothing; the other links keep their meshes, and the physics
(collision meshes, inertia, joints) is untouched.

The meshes are Franka Emika's as ``pybullet_data`` ships them, under the Apache License 2.0
(``pybullet_data/franka_panda/LICENSE.txt``; the URDF says it was generated from
``panda_arm_hand.urdf.xacro``, franka_description's); the copy refers to them where they are
installed rather than copying them.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import pybullet_data

#: The arm's links the wrist camera never sees (``panda_link8`` has no visual to hide).
HIDDEN_LINKS = tuple(f"panda_link{i}" for i in range(3, 8))

#: One triangle with its three corners at the origin: a mesh PyBullet loads and never draws.
EMPTY_OBJ = "v 0 0 0\nv 0 0 0\nv 0 0 0\nf 1 2 3\n"

#: Bumped when :func:`hide_visuals`' output changes, so old cached copies are not reused.
_FORMAT = 3


def hide_visuals(urdf_text: str, links, mesh_folder, empty_mesh) -> str:
    """A URDF whose ``links`` draw nothing, with every mesh path made absolute.

    A link without any ``<visual>`` would not do: PyBullet then draws its collision shapes
    (seen: the arm in the loader's random colours), and a box of size zero is drawn with the
    collision margin, as a 4 cm blob. So each visual's geometry becomes ``empty_mesh``, a mesh
    of one degenerate triangle that never covers a pixel, nor a texel of the shadow map.
    Materials defined inside a hidden visual (``panda_white``, which the hand and fingers use by
    name) are kept as top-level materials.

    Parameters
    ----------
    urdf_text : str
        The URDF's XML.
    links : iterable of str
        Names of the links to hide.
    mesh_folder : str or Path
        The folder ``package://`` paths are relative to (the URDF's own folder).
    empty_mesh : str or Path
        Absolute path of a mesh that draws nothing (:data:`EMPTY_OBJ` written to a file).

    Returns
    -------
    str
        The new URDF's XML.

    Raises
    ------
    ValueError
        When a link of ``links`` is not in the URDF.

    Examples
    --------
    >>> text = ('<robot name="r"><link name="a"><visual><geometry><mesh filename="package://m.obj"/>'
    ...         '</geometry><material name="w"><color rgba="1 1 1 1"/></material></visual></link></robot>')
    >>> out = hide_visuals(text, ["a"], "/data", "/cache/empty.obj")
    >>> '<mesh filename="/cache/empty.obj"' in out, '<material name="w"><color' in out
    (True, True)
    """
    robot = ET.fromstring(urdf_text)
    wanted = set(links)
    found = set()
    for link in robot.findall("link"):
        if link.get("name") not in wanted:
            continue
        found.add(link.get("name"))
        for visual in link.findall("visual"):
            for material in visual.findall("material"):
                if len(material):  # a definition, not a reference: keep it for other links
                    robot.insert(0, material)
                    visual.remove(material)
                    visual.append(ET.Element("material", name=material.get("name")))
            geometry = visual.find("geometry")
            for child in list(geometry):
                geometry.remove(child)
            ET.SubElement(geometry, "mesh", filename=str(empty_mesh))
    if wanted - found:
        raise ValueError(f"links {sorted(wanted - found)} are not in the URDF")
    for mesh in robot.iter("mesh"):  # after the hiding: empty_mesh is absolute already
        name = mesh.get("filename")
        if name.startswith("package://"):
            mesh.set("filename", str(Path(mesh_folder) / name[len("package://"):]))
    return ET.tostring(robot, encoding="unicode")


def cache_folder() -> Path:
    """Where the URDF variants are written: ``$LITEBOT_CACHE`` or a per-user temporary folder."""
    uid = os.getuid() if hasattr(os, "getuid") else 0
    return Path(os.environ.get("LITEBOT_CACHE") or Path(tempfile.gettempdir()) / f"litebot-cache-{uid}")


def _write_once(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file, so a concurrent worker never reads
    half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def wrist_panda_urdf() -> str:
    """The path of ``franka_panda/panda.urdf`` with :data:`HIDDEN_LINKS` hidden (:func:`hide_visuals`),
    written on first use to :func:`cache_folder` under the SHA-256 of the source and its folder
    (the copy names its meshes by absolute path: two virtualenvs with the same pybullet_data
    must not share one)."""
    source = Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"
    text = source.read_text()
    digest = hashlib.sha256(f"{_FORMAT}:{source.resolve()}:{text}".encode()).hexdigest()[:16]
    path = cache_folder() / f"panda-wrist-{digest}.urdf"
    empty = cache_folder() / "empty.obj"
    if not empty.exists():
        _write_once(empty, EMPTY_OBJ)
    if not path.exists():
        _write_once(path, hide_visuals(text, HIDDEN_LINKS, source.parent, empty))
    return str(path)
