"""The subject interface and the helpers that subjects' loaders share (see the package)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from looking.errors import MissingInput

#: Joint types a subject's reset draws and its registry names, as ints (a numpy integer does
#: not compare equal to MuJoCo's enum inside ``in``).
HINGE_OR_SLIDE = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))

#: A registry builder: (compiled scene model, the subject) -> sensors by name.
RegistryBuilder = Callable[[mujoco.MjModel, "Subject"], dict]


@dataclass(frozen=True)
class Subject:
    """One watched body. Registered subjects live in :data:`SUBJECTS`; see
    ``docs/subjects.md`` for how to add one."""

    name: str
    """Registry name (``EnvConfig.subject``)."""
    description: str
    """One line for ``looking subjects``: what the body is and where its model comes from."""
    load: Callable[[], mujoco.MjSpec]
    """A fresh, prepared MjSpec of the subject alone (its own lights and task objects removed,
    anything it needs fixed applied). Loaded from an installed package or the user's file."""
    center_bodies: tuple[str, ...]
    """Bodies whose mean position at the default pose is the point the camera bot circles."""
    key_bodies: tuple[str, ...]
    """Bodies whose positions stand for "the subject in view" (any of them in the image)."""
    registry: RegistryBuilder
    """Builds the subject's named sensors (:class:`looking.env.sensors.SensorSpec`) from the
    compiled scene model."""
    aliases: dict[str, str] = field(default_factory=dict)
    """Short target names for registry names (the hand's are the paper's five)."""
    floor_geom: str | None = None
    """The model's floor geom, restyled by the scene; None: the scene adds its own floor."""
    collision_groups: tuple[int, ...] = (0, 1, 2)
    """Geom groups the agent's camera draws with ``render_geometry='collision'``."""
    visual_groups: tuple[int, ...] = (0, 1, 2)
    """Geom groups the agent's camera draws with ``render_geometry='visual'``, and the
    overview camera always."""
    box_offset: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    """Where the box prop goes at reset: a uniform offset from the centre within (low, high),
    metres; None: the box is put out of the scene (it is drawn all the same, so the random
    draws of every reset are the same for every subject)."""
    overview_offset: tuple[float, float, float] = (0.75, 0.55, 0.55)
    """Position of the third-person camera from the centre, metres (it looks at the centre)."""
    targets: tuple[str, ...] = ()
    """Its default target sensors (``EnvConfig.target_sensors`` when not given)."""


# -- helpers shared by the subjects' loaders ----------------------------------------------


def package_dir(package: str, *parts: str) -> Path:
    """A directory inside an installed package, found without importing it."""
    import importlib.util

    spec = importlib.util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        raise MissingInput(f"{package} is not installed; it provides this subject's model (pip install {package.replace('_', '-')})")
    return Path(next(iter(spec.submodule_search_locations))).joinpath(*parts)


def remove_lights(spec: mujoco.MjSpec) -> None:
    """Delete the model's own lights: the scene adds the two it randomizes."""
    for light in list(spec.lights):
        spec.delete(light)


def hold_free_roots(spec: mujoco.MjSpec) -> list[str]:
    """Remove every free joint, so that its body stays where the model puts it (welded to its
    parent) and the rest of the body writhes about it. Returns the bodies held."""
    held = []
    for joint in list(spec.joints):
        if joint.type == mujoco.mjtJoint.mjJNT_FREE:
            held.append(joint.parent.name)
            spec.delete(joint)
    return held


def add_joint_sensors(spec: mujoco.MjSpec) -> None:
    """A JOINTPOS sensor ``jointpos:<joint>`` for every hinge and slide joint that has none."""
    sensed = {s.objname for s in spec.sensors if s.type == mujoco.mjtSensor.mjSENS_JOINTPOS}
    for joint in spec.joints:
        if joint.type in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE) and joint.name and joint.name not in sensed:
            spec.add_sensor(
                name=f"jointpos:{joint.name}", type=mujoco.mjtSensor.mjSENS_JOINTPOS, objtype=mujoco.mjtObj.mjOBJ_JOINT, objname=joint.name
            )


def name_unnamed_joints(spec: mujoco.MjSpec) -> None:
    """Give every unnamed joint a name (``joint<k>``), so that it can be a named sensor."""
    taken = {j.name for j in spec.joints}
    for k, joint in enumerate(spec.joints):
        if not joint.name:
            name = f"joint{k}"
            while name in taken:
                name += "_"
            joint.name = name
            taken.add(name)


def joint_registry(model: mujoco.MjModel, subject: Subject, strip: str = "") -> dict:
    """``joint:<name>`` for every JOINTPOS sensor on one of the subject's hinge or slide joints
    (``strip`` removed from the joint's name), in rad or m, bounded by the joint's range; an
    unlimited hinge is bounded by [-pi, pi] and an unlimited slide by [-1, 1] m. Then the
    subject's aliases."""
    from looking.env.sensors import SensorSpec, add_aliases

    reg: dict = {}
    for i in range(model.nsensor):
        if model.sensor_type[i] != mujoco.mjtSensor.mjSENS_JOINTPOS:
            continue
        joint = int(model.sensor_objid[i])
        jname = model.joint(joint).name
        if jname.startswith("cambot:"):
            continue
        slide = model.jnt_type[joint] == mujoco.mjtJoint.mjJNT_SLIDE
        if model.jnt_limited[joint]:
            lo, hi = (float(x) for x in model.jnt_range[joint])
        else:
            lo, hi = (-1.0, 1.0) if slide else (-math.pi, math.pi)
        short = jname.removeprefix(strip)
        reg[f"joint:{short}"] = SensorSpec(
            f"joint:{short}", "joint", (i,), (lo, hi), "m" if slide else "rad", joint, (), f"{'position' if slide else 'angle'} of joint {jname}"
        )
    return add_aliases(reg, subject.aliases)


def servo_positions(spec: mujoco.MjSpec, kp: dict[str, float], dampratio: float = 1.0) -> None:
    """Replace each named joint's actuator with a position servo of stiffness ``kp[joint]``
    (N m/rad or N/m) over the joint's range, critically damped by default: the body then
    follows the Perlin driver's smooth random targets, as the hand's position actuators do."""
    by_joint = {a.target: a for a in spec.actuators}
    for jname, gain in kp.items():
        joint = spec.joint(jname)
        if joint is None:
            raise KeyError(f"joint {jname!r} is not in the model")
        old = by_joint.get(jname)
        name = old.name if old is not None and old.name else jname
        if old is not None:
            spec.delete(old)
        act = spec.add_actuator(name=name, target=jname, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=gain, dampratio=dampratio)
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = joint_range(spec, joint)


def joint_range(spec: mujoco.MjSpec, joint: mujoco.MjsJoint) -> list[float]:
    """A joint's range in the compiled model's units (radians for a hinge, whatever the
    model's ``<compiler angle>``): a control range is never converted from degrees."""
    lo, hi = (float(x) for x in joint.range)
    if spec.compiler.degree and joint.type == mujoco.mjtJoint.mjJNT_HINGE:
        lo, hi = math.radians(lo), math.radians(hi)
    return [lo, hi]


def default_positions(model: mujoco.MjModel, bodies: tuple[str, ...]) -> np.ndarray:
    """(len(bodies), 3) world positions of ``bodies`` at the compiled ``model``'s default pose."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    out = []
    for name in bodies:
        i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        if i < 0:
            raise KeyError(f"body {name!r} not found in the subject's model")
        out.append(data.xpos[i].copy())
    return np.array(out)
