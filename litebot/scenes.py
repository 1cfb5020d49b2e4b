"""Trials and suites: the scene file format every part of litebot shares.

A trial is JSON such as::

    {"id": "mug-1", "task": "mug",
     "objects": [{"name": "mug", "position": [0.5, 0.0, 0.45], "euler": [0, 0, -0.5236]}],
     "distractors": [{"name": "lego", "position": [0.62, 0.1, 0.45], "euler": [0, 0, 0]}]}

and a suite is ``{"name": ..., "trials": [...]}``. A trial may also hold ``"clutter"``: objects that
no demonstration knows (:data:`CLUTTER_NAMES`: the duck, the teddy, a small cube or sphere, or one
of pybullet_data's thousand random shapes as ``random-042``), which LiteBot must ignore. Positions are metres in the world frame; Euler
angles are xyz in radians, as ``pybullet.getQuaternionFromEuler`` takes them. Objects are dropped
from that pose and settle on the table; for the domino line the pose is its first domino's.
A two-object task (thesis 5.1, :data:`MULTISTAGE_TASKS`: ``lego_tray``, ``ball_tray``,
``lego_jenga``) has both its objects in ``objects``: the one it picks and the one it puts that
into or onto (the tray, :data:`PROP_NAMES`, is no task by itself).
This module only reads, checks and draws the files: ``litebot.sim.World.from_trial`` builds them,
and :func:`generate_suite` draws fresh ones around the demonstrations' scenes.

Your own object and task (thesis 5.5: the thesis's suite was limited by the simulator's
built-in objects): :func:`litebot.sim.objects.register_object` and
:func:`litebot.sim.tasks.register_task` add them, and this module then reads, checks and
draws trials of them as it does the shipped ones (:func:`object_names`, :func:`task_names`).
A child process (a suite's checks, an evaluation's workers and worlds) learns them from the
files named in ``LITEBOT_PLUGINS`` (:func:`load_plugins`), which ``litebot suite/eval/run
--plugin FILE`` sets.
"""

from __future__ import annotations

import importlib
import importlib.util
import json
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, Tuple

import numpy as np

from .rotations import (axis_angle_to_quat, euler_xyz_to_quat, quat_multiply, quat_rotate_vector,
                        quat_to_euler_xyz)

OBJECT_NAMES = ("lego", "mug", "ball", "jenga", "domino")
#: Objects that something is put onto or into and that are no task by themselves: the tray
#: (pybullet_data's ``tray/traybox.urdf``, scaled to fit the table: ``litebot.sim.objects``).
PROP_NAMES = ("tray",)
#: Two-object tasks (thesis 5.1: pick the spoon, then place it in the mug): the object picked,
#: then the object it is put into or onto. Their stages follow that order; underscores keep trial
#: ids such as ``lego_tray-3`` readable.
MULTISTAGE_TASKS = {"lego_tray": ("lego", "tray"), "ball_tray": ("ball", "tray"),
                    "lego_jenga": ("lego", "jenga")}
#: The five single-object tasks, each named after the object it manipulates, then the two-object
#: ones.
TASK_NAMES = OBJECT_NAMES + tuple(MULTISTAGE_TASKS)
#: Objects with no demonstration, for clutter: pybullet_data's duck, teddy, 5 cm cube and 6 cm
#: sphere (the ball's mesh untinted), and ``random-000`` .. ``random-999`` for its random shapes.
CLUTTER_NAMES = ("duck", "teddy", "cube", "sphere")
RANDOM_SHAPES = 1000


# -- your own objects and tasks ---------------------------------------------------------------

#: The environment variable naming plugin files (``os.pathsep``-separated ``.py`` paths or module
#: names) that register objects and tasks; child processes inherit it.
PLUGINS_ENV = "LITEBOT_PLUGINS"
_USER_OBJECTS: Dict[str, None] = {}  # names registered by litebot.sim.objects.register_object
_USER_TASKS: Dict[str, Tuple[str, ...]] = {}  # task -> its objects (litebot.sim.tasks.register_task)
_USER_SCENES: Dict[str, "Trial"] = {}  # task -> its demonstration's scene
_LOADED_PLUGINS: set = set()


def load_plugins(paths=None) -> list:
    """Import each plugin not imported yet: ``paths`` (a list), or those ``LITEBOT_PLUGINS``
    names. A plugin is a ``.py`` file or a module whose import registers objects and tasks.

    Returns the plugins imported by this call. The lookups below (:func:`object_names`,
    :func:`task_names`, :func:`task_objects`) call it, so a worker process that reads a trial of
    a registered task imports what registers it first.
    """
    if paths is None:
        paths = [x for x in os.environ.get(PLUGINS_ENV, "").split(os.pathsep) if x]
    done = []
    for path in paths:
        key = str(Path(path).resolve()) if str(path).endswith(".py") else str(path)
        if key in _LOADED_PLUGINS:
            continue
        _LOADED_PLUGINS.add(key)  # first: a plugin's own registrations call the lookups
        if key.endswith(".py"):
            spec = importlib.util.spec_from_file_location(f"litebot_plugin_{len(_LOADED_PLUGINS)}", key)
            if spec is None:
                raise SceneError(f"plugin {path!r}: not a Python file")
            module = importlib.util.module_from_spec(spec)
            sys.modules[spec.name] = module  # as an import would: its dataclasses, pickling
            try:
                spec.loader.exec_module(module)
            except FileNotFoundError:
                _LOADED_PLUGINS.discard(key)
                del sys.modules[spec.name]
                raise SceneError(f"plugin {path!r}: no such file") from None
        else:
            importlib.import_module(key)
        done.append(path)
    return done


def use_plugin(path) -> None:
    """Import plugin ``path`` here and name it in ``LITEBOT_PLUGINS``, so that the processes
    started from now on (a suite's checks, an evaluation's workers and worlds) import it too."""
    path = str(Path(path).resolve()) if str(path).endswith(".py") else str(path)
    load_plugins([path])  # a missing file raises here, before any child is told of it
    listed = [x for x in os.environ.get(PLUGINS_ENV, "").split(os.pathsep) if x]
    if path not in listed:
        os.environ[PLUGINS_ENV] = os.pathsep.join(listed + [path])


def _check_new_name(name: str, kind: str) -> None:
    if not isinstance(name, str) or not name or "-" in name or name != name.strip():
        raise SceneError(f"{kind} name {name!r}: a non-empty string without '-' or spaces at its "
                         "ends (trial ids are '<task>-<n>')")
    if name in OBJECT_NAMES + PROP_NAMES + tuple(MULTISTAGE_TASKS) or is_clutter(name):
        raise SceneError(f"{kind} name {name!r} is one LiteBot ships (an object, a prop, a task "
                         "or clutter); choose another")


def register_object_name(name: str) -> None:
    """Make ``name`` an object a trial may hold (:func:`litebot.sim.objects.register_object`
    calls this; it also says how to load the object). Registering it again is allowed."""
    _check_new_name(name, "object")
    _USER_OBJECTS[name] = None


def register_task_name(task: str, objects: Tuple[str, ...], demo_scene=None) -> None:
    """Make ``task`` a task over registered ``objects`` (one per stage), with its demonstration's
    scene (a :class:`Trial` or its JSON: where :func:`generate_suite` draws trials around).
    :func:`litebot.sim.tasks.register_task` calls this with the task's check."""
    if task not in _USER_OBJECTS:
        _check_new_name(task, "task")
    objects = tuple(objects)
    unknown = [o for o in objects if o not in object_names() + PROP_NAMES]
    if not objects or unknown:
        raise SceneError(f"task {task!r}: objects {list(objects)} must be known objects; unknown "
                         f"{unknown} (register them first: litebot.sim.objects.register_object)")
    _USER_TASKS[task] = objects
    _USER_SCENES.pop(task, None)
    if demo_scene is not None:
        scene = demo_scene if isinstance(demo_scene, Trial) else parse_trial(demo_scene)
        if scene.task != task:
            raise SceneError(f"task {task!r}: its demonstration scene is of task {scene.task!r}")
        _USER_SCENES[task] = scene


def object_names() -> Tuple[str, ...]:
    """The objects a trial's ``objects`` may hold: :data:`OBJECT_NAMES`, then the registered ones
    (the props, :data:`PROP_NAMES`, besides)."""
    load_plugins()
    return OBJECT_NAMES + tuple(n for n in _USER_OBJECTS if n not in OBJECT_NAMES)


def task_names() -> Tuple[str, ...]:
    """Every task: :data:`TASK_NAMES`, then the registered ones in the order they were."""
    load_plugins()
    return TASK_NAMES + tuple(_USER_TASKS)


def registered_scenes() -> Dict[str, "Trial"]:
    """The registered tasks' demonstration scenes, by task."""
    load_plugins()
    return dict(_USER_SCENES)


def task_objects(task: str) -> Tuple[str, ...]:
    """The objects ``task`` manipulates, one per stage: ``(task,)`` for a single-object task,
    ``(picked, placed onto or into)`` for a two-object one (:data:`MULTISTAGE_TASKS`).

    Raises
    ------
    KeyError
        For a name that is no task of :data:`TASK_NAMES`.

    Examples
    --------
    >>> task_objects("mug"), task_objects("lego_tray")
    (('mug',), ('lego', 'tray'))
    """
    if task in MULTISTAGE_TASKS:
        return MULTISTAGE_TASKS[task]
    if task in OBJECT_NAMES:
        return (task,)
    if task not in _USER_TASKS:
        load_plugins()
    if task in _USER_TASKS:
        return _USER_TASKS[task]
    raise KeyError(f"no task {task!r}; known tasks are {list(task_names())}")


def is_clutter(name: str) -> bool:
    """Whether ``name`` is a clutter object (:data:`CLUTTER_NAMES` or ``random-NNN``)."""
    if name in CLUTTER_NAMES:
        return True
    head, _, number = str(name).partition("-")
    return head == "random" and len(number) == 3 and number.isdigit()


class SceneError(ValueError):
    """A trial or suite that cannot be built; the message names the trial and the field."""


@dataclass(frozen=True)
class ObjectSpec:
    """One object to drop onto the table.

    Attributes
    ----------
    name : str
        One of :data:`OBJECT_NAMES` or :data:`PROP_NAMES` (or a clutter name).
    position : tuple of 3 floats
        Drop position in the world, metres.
    euler : tuple of 3 floats
        Drop orientation, Euler xyz in radians.
    """

    name: str
    position: Tuple[float, float, float]
    euler: Tuple[float, float, float] = (0.0, 0.0, 0.0)

    def to_json(self) -> dict:
        return {"name": self.name, "position": list(self.position), "euler": list(self.euler)}


@dataclass(frozen=True)
class Trial:
    """A scene and the task to do in it."""

    id: str
    task: str
    objects: Tuple[ObjectSpec, ...]
    distractors: Tuple[ObjectSpec, ...] = ()
    notes: str = ""
    clutter: Tuple[ObjectSpec, ...] = ()

    @property
    def target(self) -> ObjectSpec:
        """The object the task is about: the first object named after the task; for a
        two-object task, the first object of the one it picks (:func:`task_objects`)."""
        return self.targets[0]

    @property
    def targets(self) -> Tuple[ObjectSpec, ...]:
        """The objects the task manipulates, one per stage (:func:`task_objects`): the first
        object of each name."""
        return tuple(next(o for o in self.objects if o.name == name)
                     for name in task_objects(self.task))

    def to_json(self) -> dict:
        out = {"id": self.id, "task": self.task, "objects": [o.to_json() for o in self.objects],
               "distractors": [o.to_json() for o in self.distractors]}
        if self.clutter:
            out["clutter"] = [o.to_json() for o in self.clutter]
        if self.notes:
            out["notes"] = self.notes
        return out


@dataclass(frozen=True)
class Suite:
    """A named list of trials with unique ids."""

    name: str
    trials: Tuple[Trial, ...] = field(default_factory=tuple)
    meta: dict = field(default_factory=dict, compare=False)

    def __getitem__(self, trial_id: str) -> Trial:
        for trial in self.trials:
            if trial.id == trial_id:
                return trial
        raise KeyError(f"suite {self.name!r} has no trial {trial_id!r}; it has {[t.id for t in self.trials]}")

    def __len__(self) -> int:
        return len(self.trials)

    def __iter__(self):
        return iter(self.trials)

    def to_json(self) -> dict:
        """The suite's JSON (``{"name", "meta" (when any), "trials"}``), as :func:`parse_suite` reads it."""
        out = {"name": self.name}
        if self.meta:
            out["meta"] = self.meta
        out["trials"] = [t.to_json() for t in self.trials]
        return out

    def save(self, path) -> Path:
        """Write the suite as JSON, one trial a line."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        data = self.to_json()
        head = "".join(f"\n {json.dumps(k)}: {json.dumps(v)}," for k, v in data.items() if k != "trials")
        lines = ",\n  ".join(json.dumps(t) for t in data["trials"])
        path.write_text("{" + head + '\n "trials": [\n  ' + lines + "\n ]\n}\n")
        return path


def _vector(value, where: str, field_name: str, default=None):
    if value is None:
        if default is not None:
            return default
        raise SceneError(f"{where}: missing field {field_name!r} (a list of 3 numbers)")
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise SceneError(f"{where}: field {field_name!r} must be a list of 3 numbers, got {value!r}")
    out = []
    for x in value:
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise SceneError(f"{where}: field {field_name!r} must hold 3 finite numbers, got {value!r}")
        out.append(float(x))
    return tuple(out)


def _object(data, where: str, clutter: bool = False) -> ObjectSpec:
    if not isinstance(data, dict):
        raise SceneError(f"{where}: each object must be a JSON object, got {data!r}")
    unknown = set(data) - {"name", "position", "euler"}
    if unknown:
        raise SceneError(f"{where}: unknown field(s) {sorted(unknown)}; an object has name, position, euler")
    name = data.get("name")
    if clutter and not is_clutter(name):
        raise SceneError(f"{where}: field 'name' is {name!r}; clutter is one of {list(CLUTTER_NAMES)} "
                         f"or random-000 .. random-{RANDOM_SHAPES - 1}")
    if not clutter and name not in OBJECT_NAMES + PROP_NAMES and name not in object_names():
        raise SceneError(f"{where}: field 'name' is {name!r}; known objects are "
                         f"{list(object_names() + PROP_NAMES)} (objects without a demonstration go in "
                         "'clutter')")
    position = _vector(data.get("position"), where, "position")
    if not (-2.0 < position[0] < 2.0 and -2.0 < position[1] < 2.0 and 0.0 <= position[2] < 2.0):
        raise SceneError(f"{where}: field 'position' {list(position)} is far outside the workspace (metres)")
    euler = _vector(data.get("euler"), where, "euler", default=(0.0, 0.0, 0.0))
    return ObjectSpec(name, position, euler)


def parse_trial(data, index: int | None = None) -> Trial:
    """Check a trial's JSON and return it as a :class:`Trial`.

    Raises
    ------
    SceneError
        Naming the trial (by id, or by index when the id is missing) and the field at fault.
    """
    label = f"trial #{index}" if index is not None else "trial"
    if not isinstance(data, dict):
        raise SceneError(f"{label}: must be a JSON object, got {type(data).__name__}")
    trial_id = data.get("id")
    if not isinstance(trial_id, str) or not trial_id:
        raise SceneError(f"{label}: field 'id' must be a non-empty string, got {trial_id!r}")
    where = f"trial {trial_id!r}"
    unknown = set(data) - {"id", "task", "objects", "distractors", "clutter", "notes"}
    if unknown:
        raise SceneError(f"{where}: unknown field(s) {sorted(unknown)}")
    task = data.get("task")
    if task not in TASK_NAMES and task not in task_names():
        raise SceneError(f"{where}: field 'task' is {task!r}; known tasks are {list(task_names())}")
    objects = data.get("objects")
    if not isinstance(objects, list) or not objects:
        raise SceneError(f"{where}: field 'objects' must be a non-empty list")
    distractors, clutter = data.get("distractors", []), data.get("clutter", [])
    for key, value in (("distractors", distractors), ("clutter", clutter)):
        if not isinstance(value, list):
            raise SceneError(f"{where}: field {key!r} must be a list")
    objs = tuple(_object(o, f"{where}, objects[{i}]") for i, o in enumerate(objects))
    dists = tuple(_object(o, f"{where}, distractors[{i}]") for i, o in enumerate(distractors))
    mess = tuple(_object(o, f"{where}, clutter[{i}]", clutter=True) for i, o in enumerate(clutter))
    for name in task_objects(task):
        if not any(o.name == name for o in objs):
            raise SceneError(f"{where}: field 'objects' has no {name!r}, an object its task needs")
    notes = data.get("notes", "")
    if not isinstance(notes, str):
        raise SceneError(f"{where}: field 'notes' must be a string")
    return Trial(trial_id, task, objs, dists, notes, mess)


def parse_suite(data) -> Suite:
    """Check a suite's JSON (``{"name": ..., "trials": [...]}``) and return a :class:`Suite`."""
    if not isinstance(data, dict):
        raise SceneError(f"suite: must be a JSON object, got {type(data).__name__}")
    name = data.get("name")
    if not isinstance(name, str) or not name:
        raise SceneError("suite: field 'name' must be a non-empty string")
    trials = data.get("trials")
    if not isinstance(trials, list) or not trials:
        raise SceneError(f"suite {name!r}: field 'trials' must be a non-empty list")
    parsed = tuple(parse_trial(t, i) for i, t in enumerate(trials))
    seen = set()
    for trial in parsed:
        if trial.id in seen:
            raise SceneError(f"suite {name!r}: trial id {trial.id!r} appears twice; ids must be unique")
        seen.add(trial.id)
    meta = data.get("meta", {})
    if not isinstance(meta, dict):
        raise SceneError(f"suite {name!r}: field 'meta' must be a JSON object")
    return Suite(name, parsed, meta)


def load_suite(path) -> Suite:
    """Read a suite file. Raises :class:`SceneError` on malformed JSON or a malformed trial."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise SceneError(f"{path}: no such suite file") from None
    except json.JSONDecodeError as e:
        raise SceneError(f"{path}: not valid JSON ({e.msg} at line {e.lineno}, column {e.colno})") from None
    try:
        return parse_suite(data)
    except SceneError as e:
        raise SceneError(f"{path}: {e}") from None


def trial_from_json(text: str) -> Trial:
    """Parse one trial given as a JSON string (for ``--trial-json``)."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise SceneError(f"trial JSON is not valid JSON ({e.msg} at column {e.colno})") from None
    return parse_trial(data)


# The scene `make demo` builds: the thesis's mug at its Table 4.1 live pose, with a lego beside it.
DEFAULT_TRIAL = parse_trial({
    "id": "mug-1", "task": "mug",
    "objects": [{"name": "mug", "position": [0.5, 0.0, 0.45], "euler": [0, 0, -0.5236]}],
    "distractors": [{"name": "lego", "position": [0.62, 0.1, 0.45], "euler": [0, 0, 0]}],
})


# -- fresh scenes ----------------------------------------------------------------------------

#: The demonstrations' scenes, one trial per task (``data/suites/demos.json``).
DEMO_SUITE = Path(__file__).resolve().parents[1] / "data" / "suites" / "demos.json"
MOVE_M = 0.10  # the task object moves uniformly within a disc of this radius ...
TURN_RAD = math.pi / 2  # ... and turns uniformly within +- this about z
TIP_RAD = math.radians(30)  # the ball also tips up to this about a horizontal axis
TIPPED = ("ball",)
#: A distractor stands at least this far, and DISTRACTOR_RATIO times farther than the task
#: object, from where its own demonstration had it: so the task meant is never in doubt.
DISTRACTOR_OWN_M = 0.12
DISTRACTOR_RATIO = 1.5
#: Distractors and clutter stand this far from the task object and from each other (centre to
#: centre, on the table; from the nearest domino of a line) and within RING_M of the task object,
#: so that the start pose's wrist view holds them.
APART_M = 0.10
RING_M = 0.22
TABLE_X, TABLE_Y = (0.30, 0.80), (-0.35, 0.35)  # where objects may stand, metres
#: The two objects of a two-object task stand at least this far apart (centre to centre, on the
#: table): the tray's rim (9 cm from its centre) then clears a lego or a ball beside it by 3 cm,
#: and a lego clears the end of a jenga block (7.5 cm from its centre) by 5 cm.
PAIR_APART_M = 0.15
PAIR_DRAWS = 50  # draws of the second object before the trial is drawn again
#: Half the size of the objects much larger than the APART_M rule assumes (the tray's side, the
#: jenga block's length), metres: added to the gap distractors and clutter keep from a task's
#: second object, so that none stands on the tray's rim or against the block's end.
HALF_SIZE_M = {"tray": 0.09, "jenga": 0.075}
DISTRACTOR_NAMES = ("lego", "mug", "ball", "jenga")  # a ten-domino line is no distractor
LINE_LENGTH_M = 0.36  # the domino line: ten dominoes 4 cm apart along its x from the first


class GenerationError(SceneError):
    """A suite the generator cannot draw: an unknown task, a share outside [0, 1], or trials
    that keep failing the feasibility check."""


@dataclass(frozen=True)
class GeneratorSettings:
    """How :func:`generate_suite` draws: its seed and shares (recorded in the suite it writes).

    Attributes
    ----------
    seed : int
    trials : int
    tasks : tuple of str
        Spread evenly: trial ``i`` is of ``tasks[i % len(tasks)]``.
    distractors : float
        Share of the trials with one or two distractors (known objects).
    clutter : float
        Share of the trials with one clutter object (:data:`CLUTTER_NAMES`, random shapes).
    max_attempts : int
        Draws per trial before :class:`GenerationError`.
    """

    seed: int
    trials: int
    tasks: Tuple[str, ...]
    distractors: float = 1 / 3
    clutter: float = 0.0
    max_attempts: int = 100

    def to_json(self) -> dict:
        return {"seed": self.seed, "trials": self.trials, "tasks": list(self.tasks),
                "distractors": self.distractors, "clutter": self.clutter,
                "move_m": MOVE_M, "turn_deg": math.degrees(TURN_RAD), "tip_deg": math.degrees(TIP_RAD)}


def _yaw_of(euler) -> float:
    return float(euler[2])


def _planar_gap(a, b) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def _line_gap(point, spec: ObjectSpec) -> float:
    """Distance on the table from ``point`` to the domino line that starts at ``spec``."""
    yaw = _yaw_of(spec.euler)
    d = (math.cos(yaw), math.sin(yaw))
    rel = (point[0] - spec.position[0], point[1] - spec.position[1])
    s = min(max(rel[0] * d[0] + rel[1] * d[1], 0.0), LINE_LENGTH_M)
    return math.hypot(rel[0] - s * d[0], rel[1] - s * d[1])


def _gap(point, spec: ObjectSpec) -> float:
    return _line_gap(point, spec) if spec.name == "domino" else _planar_gap(point, spec.position)


def _tipped_euler(rng, yaw: float) -> tuple:
    """Euler xyz of a turn by ``yaw`` about z followed by a tip of up to TIP_RAD about a
    horizontal axis drawn uniformly."""
    azimuth = rng.uniform(-math.pi, math.pi)
    tip = axis_angle_to_quat([math.cos(azimuth), math.sin(azimuth), 0.0], rng.uniform(0.0, TIP_RAD))
    turn = axis_angle_to_quat([0.0, 0.0, 1.0], yaw)
    return tuple(float(a) for a in quat_to_euler_xyz(quat_multiply(tip, turn)))


def _move_target(rng, demo: ObjectSpec):
    r, phi = MOVE_M * math.sqrt(rng.uniform()), rng.uniform(-math.pi, math.pi)
    turn = rng.uniform(-TURN_RAD, TURN_RAD)
    position = (demo.position[0] + r * math.cos(phi), demo.position[1] + r * math.sin(phi), demo.position[2])
    yaw = _yaw_of(demo.euler) + turn
    euler = _tipped_euler(rng, yaw) if demo.name in TIPPED else (0.0, 0.0, yaw)
    spec = ObjectSpec(demo.name, tuple(round(x, 4) for x in position), tuple(round(a, 4) for a in euler))
    # what the notes and the distractor rule use: the move as written, after rounding
    return spec, _planar_gap(spec.position, demo.position), turn


def _on_table(point) -> bool:
    return TABLE_X[0] <= point[0] <= TABLE_X[1] and TABLE_Y[0] <= point[1] <= TABLE_Y[1]


def _place_near(rng, target: ObjectSpec, taken, ok, draws: int = 200):
    """A point within RING_M of the target, APART_M from it and from ``taken``, for which
    ``ok(point)`` holds; None after ``draws`` tries."""
    for _ in range(draws):
        r, phi = rng.uniform(APART_M, RING_M), rng.uniform(-math.pi, math.pi)
        base = target.position
        if target.name == "domino":  # anywhere along the line
            yaw = _yaw_of(target.euler)
            s = rng.uniform(0.0, LINE_LENGTH_M)
            base = (base[0] + s * math.cos(yaw), base[1] + s * math.sin(yaw))
        point = (base[0] + r * math.cos(phi), base[1] + r * math.sin(phi))
        if (_on_table(point) and _gap(point, target) >= APART_M
                and all(_planar_gap(point, q) >= APART_M for q in taken) and ok(point)):
            return point
    return None


def _move_targets(rng, demo: Trial):
    """The task's objects moved and turned independently, each as :func:`_move_target` moves one.

    Returns ``[(spec, moved_m, turned_rad), ...]``, one per object; for two objects the second
    is drawn again until both stand on the table :data:`PAIR_APART_M` apart, and None is
    returned when no draw of :data:`PAIR_DRAWS` does.
    """
    first, *others = demo.targets
    moves = [_move_target(rng, first)]
    for other in others:
        for _ in range(PAIR_DRAWS):
            move = _move_target(rng, other)
            if (_on_table(move[0].position) and _on_table(moves[0][0].position)
                    and _planar_gap(move[0].position, moves[0][0].position) >= PAIR_APART_M):
                moves.append(move)
                break
        else:
            return None
    return moves


def _move_note(spec: ObjectSpec, moved: float, turned: float) -> Tuple[str, str]:
    text = f"moved {100 * moved:.1f} cm and turned {math.degrees(turned):+.0f} deg about z"
    return text, (f"tipped {math.degrees(_tilt(spec.euler)):.0f} deg" if spec.name in TIPPED else "")


def _move_notes(moves) -> str:
    """How far each object moved and turned from the demonstration (and how far apart two are)."""
    if len(moves) == 1:
        text, tip = _move_note(*moves[0])
        return f"{text} from the demonstration" + (f"; {tip}" if tip else "")
    parts = []
    for spec, moved, turned in moves:
        text, tip = _move_note(spec, moved, turned)
        parts.append(f"the {spec.name} {text}" + (f" ({tip})" if tip else ""))
    a, b = moves[0][0].position, moves[1][0].position
    return (", ".join(parts) + " from the demonstration; "
            f"they stand {100 * _planar_gap(a, b):.1f} cm apart")


def _draw_trial(rng, trial_id: str, demo: Trial, demo_scenes: Dict[str, Trial],
                n_distractors: int, n_clutter: int):
    moves = _move_targets(rng, demo)
    if moves is None:
        return None
    targets = tuple(m[0] for m in moves)
    target, moved = targets[0], max(m[1] for m in moves)
    notes = [_move_notes(moves)]

    def clear(q):  # of the task's second object, its size counted
        return all(_gap(q, t) >= APART_M + HALF_SIZE_M.get(t.name, 0.0) for t in targets[1:])

    taken, distractors, clutter = [], [], []
    kinds = [k for k in DISTRACTOR_NAMES if k not in task_objects(demo.task) and k in demo_scenes]
    for name in rng.permutation(kinds)[:n_distractors]:
        name = str(name)
        own = demo_scenes[name].target.position
        far = max(DISTRACTOR_OWN_M, DISTRACTOR_RATIO * moved)
        point = _place_near(rng, target, taken, lambda q: _planar_gap(q, own) >= far and clear(q))
        if point is None:
            return None
        taken.append(point)
        distractors.append(ObjectSpec(name, (round(point[0], 4), round(point[1], 4), 0.45),
                                      (0.0, 0.0, round(rng.uniform(-math.pi, math.pi), 4))))
        notes.append(f"a {name} distractor {100 * _gap(point, target):.1f} cm away, "
                     f"{100 * _planar_gap(point, own):.1f} cm from its demonstration's place")
    for _ in range(n_clutter):
        named = rng.uniform() < 0.5
        name = (CLUTTER_NAMES[rng.integers(len(CLUTTER_NAMES))] if named
                else f"random-{rng.integers(RANDOM_SHAPES):03d}")
        point = _place_near(rng, target, taken, clear)
        if point is None:
            return None
        taken.append(point)
        clutter.append(ObjectSpec(name, (round(point[0], 4), round(point[1], 4), 0.46),
                                  (0.0, 0.0, round(rng.uniform(-math.pi, math.pi), 4))))
        notes.append(f"{name} clutter {100 * _gap(point, target):.1f} cm away")
    return Trial(trial_id, demo.task, targets, tuple(distractors), "; ".join(notes), tuple(clutter))


def _tilt(euler) -> float:
    """The angle between the object's z axis and the world's (radians) for Euler xyz angles."""
    z = quat_rotate_vector(euler_xyz_to_quat(euler), [0.0, 0.0, 1.0])
    return math.acos(max(-1.0, min(1.0, float(z[2]))))


def _one_trial(settings: GeneratorSettings, index: int, demo_scenes: Dict[str, Trial],
               extras: tuple, check):
    """Draw trial ``index`` until ``check`` passes it; its draws depend on (seed, index) only."""
    task = settings.tasks[index % len(settings.tasks)]
    n_distractors, n_clutter = extras
    reasons = []
    for attempt in range(settings.max_attempts):
        rng = np.random.default_rng([settings.seed, index, attempt])
        n_d = int(rng.integers(1, 3)) if n_distractors else 0
        trial = _draw_trial(rng, f"{task}-s{settings.seed}-{index:03d}", demo_scenes[task],
                            demo_scenes, n_d, n_clutter)
        if trial is None:
            reasons.append("no room: for its second object, distractors or clutter")
            continue
        verdict = check(trial) if check is not None else True
        if verdict:
            return trial, attempt + 1, reasons
        reasons.append(getattr(verdict, "message", "failed the check"))
    raise GenerationError(f"trial {index} ({task}): no draw of {settings.max_attempts} passed the "
                          f"feasibility check; the last reasons: {reasons[-3:]}")


def _demo_scenes(demo_scenes) -> Dict[str, Trial]:
    if demo_scenes is None:
        demo_scenes = load_suite(DEMO_SUITE)
    elif isinstance(demo_scenes, (str, Path)):
        demo_scenes = load_suite(demo_scenes)
    scenes: Dict[str, Trial] = {}
    for trial in demo_scenes:
        scenes.setdefault(trial.task, trial)
    for task, trial in registered_scenes().items():  # after the shipped: their draws stay the same
        scenes.setdefault(task, trial)
    return scenes


def generator_settings(seed: int, trials: int, tasks=None, distractors: float = 1 / 3,
                       clutter: float = 0.0, demo_scenes=None,
                       max_attempts: int = 100) -> GeneratorSettings:
    """Check a generator request; raise :class:`GenerationError` naming what is wrong."""
    scenes = _demo_scenes(demo_scenes)
    known = [t for t in scenes if t in task_names()]
    # two-object tasks only when named: a seed's default suite stays the one drawn before them
    tasks = tuple([t for t in known if t in OBJECT_NAMES] if not tasks else tasks)
    unknown = [t for t in tasks if t not in known]
    if unknown:
        raise GenerationError(f"unknown task(s) {unknown}: tasks with a demonstration scene and a "
                              f"task check are {known}")
    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
        raise GenerationError(f"trials must be a positive whole number, got {trials!r}")
    for label, share in (("distractors", distractors), ("clutter", clutter)):
        if not 0.0 <= share <= 1.0:
            raise GenerationError(f"{label} is a share of the trials, within [0, 1]; got {share!r}")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise GenerationError(f"seed must be a whole number >= 0, got {seed!r}")
    return GeneratorSettings(seed, trials, tasks, float(distractors), float(clutter), max_attempts)


def generate_suite(seed: int, trials: int, tasks=None, distractors: float = 1 / 3,
                   clutter: float = 0.0, check=None, demo_scenes=None, jobs: int = 1,
                   max_attempts: int = 100, progress: bool = False) -> "Suite":
    """Draw a suite of fresh trials around the demonstrations' scenes, deterministic per seed.

    For each trial, the task object is moved from its demonstration's scene uniformly within a
    disc of :data:`MOVE_M` (10 cm) and turned uniformly within +-90 degrees about z; the ball is
    also tipped up to 30 degrees (the thesis's one object turned about another axis, 4.2.1). For a
    domino line the pose moved is its first domino's. A two-object task (thesis 5.1) moves and
    turns each of its objects so, independently, the second drawn again until the two stand on
    the table at least :data:`PAIR_APART_M` (15 cm) apart. In a share ``distractors`` of the
    trials one or two other known objects stand near the (first) task object (within 22 cm, at
    least 10 cm off it and off the second, plus the tray's rim), each at least 12 cm, and 1.5
    times farther than the task objects moved, from where its own demonstration had it: so which
    task is meant is never in doubt (see ``data/README-eval.md``). In a share ``clutter`` of the
    trials, one object with no demonstration stands near it.

    Parameters
    ----------
    seed : int
    trials : int
        Spread evenly over ``tasks`` (trial ``i`` is of ``tasks[i % len(tasks)]``).
    tasks : sequence of str, optional
        Any task of ``demo_scenes`` that has a task check (:func:`task_names`: the shipped and
        the registered, whose demonstration scenes join ``demo_scenes``'). Default: every
        single-object one (:data:`OBJECT_NAMES`); the two-object tasks (:data:`MULTISTAGE_TASKS`)
        are drawn when named, so that the default suite of a seed is the one it drew before them.
    distractors, clutter : float
        Shares of the trials, in [0, 1]; the trials that get them are drawn from the seed.
    check : callable, optional
        ``check(trial)`` is truthy when the trial is fit to evaluate on; a falsy answer's
        ``message`` says why. Each trial is drawn again (from ``(seed, index, attempt)``) until
        it passes. ``litebot.sim.feasibility.Checker`` builds the scene and solves it from ground
        truth; ``litebot suite`` always uses it. None draws without checking.
    demo_scenes : Suite or path, optional
        The demonstrations' scenes (default :data:`DEMO_SUITE`).
    jobs : int
        Trials checked in parallel (joblib processes); the suite does not depend on it.
    max_attempts : int
        Draws per trial before giving up.
    progress : bool
        A progress bar (tqdm) over the trials.

    Returns
    -------
    Suite
        Named ``generated-s<seed>``; its ``meta`` holds the settings and how many draws each
        trial took.

    Raises
    ------
    GenerationError
        For an unknown task, a share outside [0, 1], or a trial no draw of which passed.

    Examples
    --------
    >>> a = generate_suite(seed=3, trials=5)
    >>> [t.task for t in a]
    ['lego', 'mug', 'ball', 'jenga', 'domino']
    >>> a.trials == generate_suite(seed=3, trials=5).trials
    True
    """
    settings = generator_settings(seed, trials, tasks, distractors, clutter, demo_scenes, max_attempts)
    scenes = _demo_scenes(demo_scenes)
    order = np.random.default_rng([seed, 1 << 20])
    with_distractors = set(order.permutation(trials)[:round(distractors * trials)].tolist())
    with_clutter = set(order.permutation(trials)[:round(clutter * trials)].tolist())
    extras = [(i in with_distractors, int(i in with_clutter)) for i in range(trials)]
    if jobs > 1:
        from joblib import Parallel, delayed
        out = Parallel(n_jobs=jobs, return_as="generator")(
            delayed(_one_trial)(settings, i, scenes, extras[i], check) for i in range(trials))
    else:
        out = (_one_trial(settings, i, scenes, extras[i], check) for i in range(trials))
    if progress:
        from tqdm import tqdm
        out = tqdm(out, total=trials, desc=f"litebot suite s{seed}", unit="trial")
    done = list(out)
    rejected: Dict[str, int] = {}
    for _, _, reasons in done:
        for why in reasons:
            key = why.split(":")[0]
            rejected[key] = rejected.get(key, 0) + 1
    meta = {"generator": settings.to_json(), "checked": check is not None,
            "draws": [n for _, n, _ in done], "rejected": rejected}
    return Suite(f"generated-s{seed}", tuple(t for t, _, _ in done), meta)
