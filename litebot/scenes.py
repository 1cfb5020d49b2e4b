"""Trials and suites: the scene file format every part of litebot shares.

A trial is JSON such as::

    {"id": "mug-1", "task": "mug",
     "objects": [{"name": "mug", "position": [0.5, 0.0, 0.45], "euler": [0, 0, -0.5236]}],
     "distractors": [{"name": "lego", "position": [0.62, 0.1, 0.45], "euler": [0, 0, 0]}]}

and a suite is ``{"name": ..., "trials": [...]}``. Positions are metres in the world frame; Euler
angles are xyz in radians, as ``pybullet.getQuaternionFromEuler`` takes them. Objects are dropped
from that pose and settle on the table; for the domino line the pose is its first domino's.
This module only reads and checks the files: ``litebot.sim.World.from_trial`` builds them.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Tuple

OBJECT_NAMES = ("lego", "mug", "ball", "jenga", "domino")
TASK_NAMES = OBJECT_NAMES  # each task is named after the object it manipulates


class SceneError(ValueError):
    """A trial or suite that cannot be built; the message names the trial and the field."""


@dataclass(frozen=True)
class ObjectSpec:
    """One object to drop onto the table.

    Attributes
    ----------
    name : str
        One of :data:`OBJECT_NAMES`.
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

    @property
    def target(self) -> ObjectSpec:
        """The object the task is about: the first object named after the task."""
        return next(o for o in self.objects if o.name == self.task)

    def to_json(self) -> dict:
        out = {"id": self.id, "task": self.task, "objects": [o.to_json() for o in self.objects],
               "distractors": [o.to_json() for o in self.distractors]}
        if self.notes:
            out["notes"] = self.notes
        return out


@dataclass(frozen=True)
class Suite:
    """A named list of trials with unique ids."""

    name: str
    trials: Tuple[Trial, ...] = field(default_factory=tuple)

    def __getitem__(self, trial_id: str) -> Trial:
        for trial in self.trials:
            if trial.id == trial_id:
                return trial
        raise KeyError(f"suite {self.name!r} has no trial {trial_id!r}; it has {[t.id for t in self.trials]}")

    def __len__(self) -> int:
        return len(self.trials)

    def __iter__(self):
        return iter(self.trials)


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


def _object(data, where: str) -> ObjectSpec:
    if not isinstance(data, dict):
        raise SceneError(f"{where}: each object must be a JSON object, got {data!r}")
    unknown = set(data) - {"name", "position", "euler"}
    if unknown:
        raise SceneError(f"{where}: unknown field(s) {sorted(unknown)}; an object has name, position, euler")
    name = data.get("name")
    if name not in OBJECT_NAMES:
        raise SceneError(f"{where}: field 'name' is {name!r}; known objects are {list(OBJECT_NAMES)}")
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
    unknown = set(data) - {"id", "task", "objects", "distractors", "notes"}
    if unknown:
        raise SceneError(f"{where}: unknown field(s) {sorted(unknown)}")
    task = data.get("task")
    if task not in TASK_NAMES:
        raise SceneError(f"{where}: field 'task' is {task!r}; known tasks are {list(TASK_NAMES)}")
    objects = data.get("objects")
    if not isinstance(objects, list) or not objects:
        raise SceneError(f"{where}: field 'objects' must be a non-empty list")
    distractors = data.get("distractors", [])
    if not isinstance(distractors, list):
        raise SceneError(f"{where}: field 'distractors' must be a list")
    objs = tuple(_object(o, f"{where}, objects[{i}]") for i, o in enumerate(objects))
    dists = tuple(_object(o, f"{where}, distractors[{i}]") for i, o in enumerate(distractors))
    if not any(o.name == task for o in objs):
        raise SceneError(f"{where}: field 'objects' has no {task!r}, the object its task needs")
    notes = data.get("notes", "")
    if not isinstance(notes, str):
        raise SceneError(f"{where}: field 'notes' must be a string")
    return Trial(trial_id, task, objs, dists, notes)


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
    return Suite(name, parsed)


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
