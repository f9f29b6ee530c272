"""A subject from any MJCF file: ``--env.subject-mjcf PATH --env.subject-center-body NAME``."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from looking.env.subjects.base import (
    HINGE_OR_SLIDE,
    Subject,
    add_joint_sensors,
    hold_free_roots,
    joint_range,
    joint_registry,
    name_unnamed_joints,
    remove_lights,
)
from looking.errors import ConfigError, MissingInput


def _subtree(model: mujoco.MjModel, root: int) -> list[int]:
    out = [root]
    for b in range(root + 1, model.nbody):
        parent = int(model.body_parentid[b])
        if parent in out:
            out.append(b)
    return out


def mjcf_subject(path: str | Path, center_body: str) -> Subject:
    """A subject from any MJCF file: its actuators are driven within their control ranges, its
    hinge and slide joints become sensors named ``joint:<joint>``, free roots are held in place,
    and the camera bot circles ``center_body``; that body and its subtree stand for the subject
    in view. Errors (a missing file, a model MuJoCo refuses, an unknown body, an actuator
    without a control range) are one line each."""
    path = Path(path).expanduser()
    if not path.is_file():
        raise MissingInput(f"--env.subject-mjcf {path}: no such file")
    if not center_body:
        raise ConfigError("--env.subject-mjcf needs --env.subject-center-body NAME: the body the camera bot circles")

    def load() -> mujoco.MjSpec:
        try:
            spec = mujoco.MjSpec.from_file(str(path))
        except Exception as e:  # MuJoCo's parser raises ValueError with a multi-line message
            raise ConfigError(f"--env.subject-mjcf {path}: MuJoCo cannot load it: {' '.join(str(e).split())}") from None
        remove_lights(spec)
        hold_free_roots(spec)
        name_unnamed_joints(spec)
        add_joint_sensors(spec)
        for k, act in enumerate(spec.actuators):
            if act.ctrllimited == mujoco.mjtLimited.mjLIMITED_TRUE or (act.ctrllimited == mujoco.mjtLimited.mjLIMITED_AUTO and act.ctrlrange[0] < act.ctrlrange[1]):
                continue
            joint = spec.joint(act.target) if act.trntype == mujoco.mjtTrn.mjTRN_JOINT else None
            if joint is not None and joint.range[0] < joint.range[1] and act.biastype == mujoco.mjtBias.mjBIAS_AFFINE:
                act.ctrllimited, act.ctrlrange = mujoco.mjtLimited.mjLIMITED_TRUE, joint_range(spec, joint)  # a servo: its joint's range
            else:
                raise ConfigError(
                    f"--env.subject-mjcf {path}: actuator {act.name or k!r} has no ctrlrange; the Perlin driver moves each actuator within its control range"
                )
        return spec

    probe = load()
    try:
        model = probe.compile()
    except Exception as e:
        raise ConfigError(f"--env.subject-mjcf {path}: MuJoCo cannot compile it: {' '.join(str(e).split())}") from None
    root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, center_body)
    if root < 0:
        names = [model.body(b).name for b in range(1, model.nbody) if model.body(b).name]
        raise ConfigError(f"--env.subject-center-body {center_body!r} is not a body of {path}; its bodies: {', '.join(names[:12])}{' ...' if len(names) > 12 else ''}")
    if model.nu == 0:
        raise ConfigError(f"--env.subject-mjcf {path}: the model has no actuators, so nothing would move it")
    key = tuple(model.body(b).name for b in _subtree(model, root) if model.body(b).name)
    floor = next(
        (model.geom(g).name for g in range(model.ngeom) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE and model.geom_bodyid[g] == 0 and model.geom(g).name),
        None,
    )
    reach = max(0.3, 1.5 * float(model.stat.extent))
    joints = [model.joint(j).name for j in range(model.njnt) if int(model.jnt_type[j]) in HINGE_OR_SLIDE]
    if not joints:
        raise ConfigError(f"--env.subject-mjcf {path}: the model has no hinge or slide joints to sense")
    return Subject(
        name=f"mjcf:{path.name}",
        description=f"a user's model, {path}, circling body {center_body}",
        load=load,
        center_bodies=(center_body,),
        key_bodies=key,
        registry=joint_registry,
        floor_geom=floor,
        overview_offset=tuple(float(x) for x in reach * np.array([0.75, 0.55, 0.55]) / np.linalg.norm([0.75, 0.55, 0.55])),
        targets=tuple(f"joint:{j}" for j in joints),
    )
