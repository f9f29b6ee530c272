"""The MuJoCo scene, composed with MjSpec: the subject, box prop, camera bot, lights, occluder.

The subject (the watched body: the paper's Shadow hand by default, see
:mod:`looking.env.subjects`) comes from an installed package or a user's MJCF file, never
from a copy in this repository; the scene adds its own pieces around it.

Camera bot kinematics (all joints velocity-servoed, see :func:`_add_cambot`)::

    base (at the hand centre) --azimuth: hinge about world z
      elevation: hinge lifting the arm from the horizontal plane, 0..pi over the top
        distance: slide along the arm, 0.2..2 m
          yaw: hinge about the camera's own vertical axis; the camera looks back
               along the arm at the hand when yaw = 0
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from looking.config import CAMBOT_RANGES, EnvConfig
from looking.env.camera import CameraGeometry
from looking.env.subjects import HINGE_OR_SLIDE, Subject, default_positions, subject_for
from looking.env.subjects.shadow_hand import COLLISION_GROUP, HAND_KEY_BODIES, VISUAL_GROUP, hand_asset_dir  # noqa: F401 (the hand's, importable from here)

#: Camera bot joint names, in action order.
CAMBOT_JOINTS: tuple[str, ...] = ("cambot:azimuth", "cambot:elevation", "cambot:distance", "cambot:yaw")
#: Geom group of our own props (box, occluder): drawn by every camera.
PROP_GROUP = 0
#: Geom group of the floor: drawn by every camera.
FLOOR_GROUP = 2
#: Geom group of the camera bot's marker, drawn only by the third-person view.
MARKER_GROUP = 5
#: The agent's camera name.
CAMERA_NAME = "cambot:eye"
#: Name of scale k's own camera (``cambot:scale<k>``), co-located with :data:`CAMERA_NAME`:
#: the batched ray tracer (:mod:`looking.env.warp_backend`) renders one model camera per
#: scale, where the OpenGL renderer re-frusta one camera per tile.
SCALE_CAMERA_PREFIX = "cambot:scale"
#: Third-person camera, for ``looking view`` and videos.
OVERVIEW_CAMERA_NAME = "overview"
#: Where a piece the subject does not use goes (the box prop of a subject without one): far
#: below the floor, out of every camera's view and of every line of sight.
OUT_OF_SCENE = (0.0, 0.0, -50.0)
#: The farthest the agent's camera's near clipping plane may be (metres): MuJoCo puts it at
#: ``vis.map.znear`` times the scene's extent (1.2 cm for the hand's scene), and the camera
#: bot comes within 0.2 m of the subject.
NEAR_CLIP_M = 0.02


@dataclass(frozen=True)
class SceneIds:
    """Indices into the compiled model that the task needs every step."""

    cambot_qpos: np.ndarray
    """qpos addresses of the 4 camera bot joints, action order."""
    cambot_dof: np.ndarray
    """qvel addresses of the 4 camera bot joints."""
    cambot_actuators: np.ndarray
    """Actuator ids of the 4 camera bot velocity servos."""
    subject_actuators: np.ndarray
    """Actuator ids of the subject's actuators (the hand's 20 position actuators)."""
    servo_qpos: np.ndarray
    """Per subject actuator, the qpos address of the joint it holds when it is a position
    servo on a joint (its initial control is that joint's position), else -1 (initial
    control 0, clipped to its range)."""
    subject_qpos: np.ndarray
    """qpos addresses of the subject's hinge and slide joints (reset draws them)."""
    subject_joint_ranges: np.ndarray
    """(n, 2) reset ranges of those joints: their ranges, an unlimited joint's default twice."""
    camera: int
    """Id of the agent's camera."""
    overview_camera: int
    """Id of the third-person camera."""
    scale_cameras: np.ndarray
    """Ids of the per-scale cameras, widest first (see :func:`_add_scale_cameras`)."""
    box_mocap: int
    """Mocap index of the box prop."""
    box_geom: int
    """Geom id of the box prop."""
    occluder_mocap: int
    """Mocap index of the occluder, -1 without one."""
    occluder_geom: int
    """Geom id of the occluder, -1 without one."""
    lights: np.ndarray
    """Ids of the lights that reset randomizes."""
    key_bodies: np.ndarray
    """Body ids whose positions stand for the subject in view (``Subject.key_bodies``)."""
    center: np.ndarray
    """(3,) world point the camera bot orbits (the hand's: between palm and middle knuckle)."""
    box_offset: np.ndarray
    """(2, 3) low and high offset of the box prop from the centre that reset draws from (zeros
    for a subject without the box: drawn all the same, so that every reset draws as many numbers)."""
    box_in_scene: bool
    """Whether the subject uses the box; without it the box stays at :data:`OUT_OF_SCENE`."""
    subject: str
    """Name of the subject."""


def _name2id(model: mujoco.MjModel, obj: mujoco.mjtObj, name: str) -> int:
    i = mujoco.mj_name2id(model, obj, name)
    if i < 0:
        raise KeyError(f"{obj.name} {name!r} not found in the scene model")
    return i


def model_timestep(cfg: EnvConfig) -> float:
    """The physics step, in seconds, that the subject's model ships with (the scene's unless
    ``EnvConfig.physics_timestep`` sets another)."""
    return float(subject_for(cfg).load().option.timestep)


def _add_cambot(spec: mujoco.MjSpec, cfg: EnvConfig, center: np.ndarray) -> None:
    """The invisible, non-colliding, velocity-servoed 4-DOF camera arm.

    Each joint's inertia is set by its armature so that the bot reaches a commanded
    velocity with time constant ``cambot_time_constant``: that inertia makes small random
    actions barely move the camera, as the paper's Random baseline relies on. Bodies carry
    negligible mass and full gravity compensation, so joint dynamics are decoupled and uniform.

    The joints have no limit constraints: the task holds the bot inside
    :data:`~looking.config.CAMBOT_RANGES` itself (:func:`hold_in_range`). A limit row in
    MuJoCo's constraint solver, even in an island of its own, changes the hand's solution in
    the last bits, and the contact-rich hand amplifies that over an episode; without one the
    hand's motion is the same, bit for bit, wherever the camera goes (tests/test_env.py).
    """
    kv = 1.0  # servo gain; only the ratio armature/kv matters
    parent = spec.worldbody
    axes = ((0, 0, 1), (0, -1, 0), (1, 0, 0), (0, 0, 1))
    kinds = (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE, mujoco.mjtJoint.mjJNT_HINGE)
    for i, (name, axis, kind, rng) in enumerate(zip(CAMBOT_JOINTS, axes, kinds, CAMBOT_RANGES)):
        body = parent.add_body(name=name, pos=center if i == 0 else [0, 0, 0])
        body.mass = 1e-4
        body.inertia = [1e-6, 1e-6, 1e-6]
        body.explicitinertial = True
        body.gravcomp = 1.0
        joint = body.add_joint(name=name, type=kind, axis=list(axis), range=list(rng))
        joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE  # held in range by hold_in_range
        joint.armature = kv * cfg.cambot_time_constant
        act = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_velocity(kv=kv)
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        vmax = cfg.cambot_max_velocity[i]
        act.ctrlrange = [-vmax, vmax]
        parent = body
    # parent is now the yaw body at the end of the arm. In its frame x points away from
    # the hand and z is the camera's vertical axis; a MuJoCo camera looks along its -z
    # with +y up, so camera x = +y_body, camera y = +z_body, camera z = +x_body.
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]], dtype=float).reshape(-1))
    fovy = cfg.camera.fov_deg
    parent.add_camera(name=CAMERA_NAME, quat=quat, fovy=fovy)
    _add_scale_cameras(parent, cfg, quat)
    parent.add_geom(
        name="cambot:marker",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.02, 0.03, 0.02],
        rgba=[0.9, 0.2, 0.2, 1.0],
        group=MARKER_GROUP,
        contype=0,
        conaffinity=0,
        mass=0,
    )
    parent.add_geom(
        name="cambot:lens",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        fromto=[0, 0, 0, -0.06, 0, 0],
        size=[0.012, 0, 0],
        rgba=[0.1, 0.1, 0.1, 1.0],
        group=MARKER_GROUP,
        contype=0,
        conaffinity=0,
        mass=0,
    )


def _add_scale_cameras(body: mujoco.MjsBody, cfg: EnvConfig, quat: np.ndarray) -> None:
    """One camera per scale at the agent's camera, its extent given by intrinsics.

    Scale k covers the tangent-plane square [c_k - h_k, c_k + h_k] x [-h_k, h_k] (see
    :mod:`looking.env.camera`). With focal length 1 and a sensor 2 h_k wide, a principal
    point offset c_k shifts that square sideways: the off-centre fovea of paper figure 7.
    The OpenGL path ignores these cameras; they add nothing to the physics.
    """
    geometry = CameraGeometry.from_config(cfg.camera)
    res = cfg.camera.resolution
    for k in range(geometry.num_scales):
        h, c = float(geometry.half_widths[k]), float(geometry.centers[k])
        cam = body.add_camera(name=f"{SCALE_CAMERA_PREFIX}{k}", quat=quat)
        cam.sensor_size = [2.0 * h, 2.0 * h]
        cam.focal_length = [1.0, 1.0]
        cam.principal_length = [c, 0.0]
        cam.resolution = [res, res]


def build_scene(cfg: EnvConfig, fast_rendering: bool = True) -> tuple[mujoco.MjModel, SceneIds]:
    """Compile the scene for ``cfg``; returns the model and the ids the task uses.

    ``fast_rendering=False`` keeps the hand model's own visual settings (4096 px shadow
    maps, multisampling, smooth capsules, shadow-casting lights): the naive baseline
    of ``looking bench env``.
    """
    subject = subject_for(cfg)
    spec = subject.load()
    alone = spec.compile()  # the subject's own joints, actuators and default pose, before ours
    n_joints, n_actuators = alone.njnt, alone.nu
    center = default_positions(alone, subject.center_bodies).mean(axis=0)
    wb = spec.worldbody
    res = cfg.camera.resolution
    # Offscreen buffer: one tile per scale side by side, and the third-person view.
    spec.visual.global_.offwidth = max(640, res * cfg.camera.scales)
    spec.visual.global_.offheight = max(480, res)
    if fast_rendering:
        spec.visual.quality.shadowsize = 0  # shadows cost most of a CPU render (issue 2)
        spec.visual.quality.offsamples = 0  # no multisampling: 21 px images gain nothing
        # Low-polygon capsules: at 21 px a CPU renderer's time goes to vertices, not
        # fragments (12 slices cost 25% more than 8 under llvmpipe, measured).
        spec.visual.quality.numslices = 8
        spec.visual.quality.numstacks = 4
    spec.visual.headlight.ambient = [0.25, 0.25, 0.25]
    spec.visual.headlight.diffuse = [0.3, 0.3, 0.3]
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]

    # A visible floor (the model's is transparent) and no mirror reflections anywhere:
    # a reflective material makes MuJoCo draw the scene a second time.
    spec.add_texture(
        name="floor:checker",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        rgb1=[0.35, 0.38, 0.42],
        rgb2=[0.25, 0.27, 0.3],
        width=64,
        height=64,
    )
    floor_mat = spec.add_material(name="floor:checker", texrepeat=[8, 8], reflectance=0.0)
    floor_mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "floor:checker"
    floor = spec.geom(subject.floor_geom) if subject.floor_geom else _add_floor(spec, alone, center)
    floor.material = "floor:checker"
    floor.group = FLOOR_GROUP
    for material in spec.materials:
        material.reflectance = 0.0

    if cfg.physics_timestep is not None:
        spec.option.timestep = cfg.physics_timestep
    _add_cambot(spec, cfg, center)

    for name, direction in (("light:key", (0.3, 0.3, -1.0)), ("light:fill", (-0.4, -0.2, -1.0))):
        light = wb.add_light(name=name, pos=[center[0], center[1], max(3.0, center[2] + 2.0)], dir=list(direction))
        light.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
        light.castshadow = not fast_rendering and name == "light:key"
        light.diffuse = [0.5, 0.5, 0.5]
        light.specular = [0.1, 0.1, 0.1]

    # Compiled beside the subject for every subject (a subject without the box has it moved to
    # OUT_OF_SCENE at reset): MuJoCo sizes the near clipping plane from the compiled scene's
    # extent, and a body compiled 50 m below it put the plane 0.5 m from the camera, so that a
    # camera closer than that saw nothing of the subject (the gripper's and the humanoid's
    # first runs, 2026-12-23; docs/notebook/subjects-2026-12-23.md).
    box = wb.add_body(name="prop:box", pos=[center[0], center[1] - 0.04, center[2] + 0.07], mocap=True)
    box.add_geom(
        name="prop:box",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.025, 0.025, 0.025],
        rgba=[0.85, 0.6, 0.3, 1.0],
        group=PROP_GROUP,
        condim=3,
    )
    if cfg.occluder:
        occ = wb.add_body(name="occluder", pos=[center[0], center[1], center[2] + 0.5], mocap=True)
        occ.add_geom(
            name="occluder",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.375, 0.375, 0.005],
            rgba=[0.5, 0.5, 0.5, 1.0],
            group=PROP_GROUP,
            contype=0,
            conaffinity=0,
        )

    # Third-person view looking at the subject from the side and above.
    eye = center + np.array(subject.overview_offset)
    forward = center - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    mat = np.stack([right, up, -forward], axis=1)  # camera axes as columns
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, mat.reshape(-1).copy())
    wb.add_camera(name=OVERVIEW_CAMERA_NAME, pos=eye, quat=quat, fovy=60)

    model = spec.compile()
    # The near clipping plane, a fraction of the scene's extent: no farther than NEAR_CLIP_M,
    # whatever a subject's floor or far-flung bodies make of the extent.
    model.vis.map.znear = min(float(model.vis.map.znear), NEAR_CLIP_M / float(model.stat.extent))
    if [model.joint(j).name for j in range(n_joints)] != [alone.joint(j).name for j in range(n_joints)]:
        raise RuntimeError(f"subject {subject.name!r}: the scene's joints do not follow the subject's")  # ids below assume it
    ids = _collect_ids(model, cfg, subject, center, n_joints, n_actuators)
    return model, ids


def _add_floor(spec: mujoco.MjSpec, alone: mujoco.MjModel, center: np.ndarray) -> mujoco.MjsGeom:
    """A floor for a subject without one: at z = 0, or under its lowest body."""
    data = mujoco.MjData(alone)
    mujoco.mj_forward(alone, data)
    z = min(0.0, float(data.xpos[1:, 2].min()) - 0.1) if alone.nbody > 1 else 0.0
    return spec.worldbody.add_geom(
        name="scene:floor", type=mujoco.mjtGeom.mjGEOM_PLANE, pos=[center[0], center[1], z], size=[2.0, 2.0, 0.1], condim=3
    )


def _servo_qpos(model: mujoco.MjModel, actuators: list[int]) -> np.ndarray:
    """qpos address of the joint each actuator holds, if it is a position servo on a joint
    (gain kp, bias -kp times the joint's position, gear 1), else -1."""
    out = []
    for a in actuators:
        servo = (
            model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
            and model.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_NONE
            and model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_AFFINE
            and model.actuator_biasprm[a, 1] == -model.actuator_gainprm[a, 0]
            and model.actuator_gear[a, 0] == 1.0
            and int(model.jnt_type[model.actuator_trnid[a, 0]]) in HINGE_OR_SLIDE
        )
        out.append(int(model.jnt_qposadr[model.actuator_trnid[a, 0]]) if servo else -1)
    return np.array(out, dtype=int)


def _collect_ids(model: mujoco.MjModel, cfg: EnvConfig, subject: Subject, center: np.ndarray, n_joints: int, n_actuators: int) -> SceneIds:
    J, A, B, G = mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_ACTUATOR, mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_GEOM
    cam_joints = [_name2id(model, J, n) for n in CAMBOT_JOINTS]
    # The subject's joints and actuators come first: the scene adds its own after them.
    subject_joints = [j for j in range(n_joints) if int(model.jnt_type[j]) in HINGE_OR_SLIDE]
    subject_acts = list(range(n_actuators))
    if not subject_acts:
        raise RuntimeError(f"subject {subject.name!r} has no actuators")
    lo_hi = model.jnt_range[subject_joints].copy()
    for k, j in enumerate(subject_joints):
        if not model.jnt_limited[j]:
            lo_hi[k] = model.qpos0[model.jnt_qposadr[j]]
    ranges = model.actuator_ctrlrange[subject_acts]
    if not (ranges[:, 0] < ranges[:, 1]).all():
        bad = [model.actuator(a).name for a, r in zip(subject_acts, ranges) if not r[0] < r[1]]
        raise RuntimeError(f"subject {subject.name!r}: actuators {bad} have no control range")
    occ_body = mujoco.mj_name2id(model, B, "occluder")
    return SceneIds(
        cambot_qpos=np.array([model.jnt_qposadr[j] for j in cam_joints]),
        cambot_dof=np.array([model.jnt_dofadr[j] for j in cam_joints]),
        cambot_actuators=np.array([_name2id(model, A, n) for n in CAMBOT_JOINTS]),
        subject_actuators=np.array(subject_acts),
        servo_qpos=_servo_qpos(model, subject_acts),
        subject_qpos=np.array([model.jnt_qposadr[j] for j in subject_joints], dtype=int),
        subject_joint_ranges=lo_hi,
        camera=_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA_NAME),
        overview_camera=_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, OVERVIEW_CAMERA_NAME),
        scale_cameras=np.array(
            [_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, f"{SCALE_CAMERA_PREFIX}{k}") for k in range(cfg.camera.scales)]
        ),
        box_mocap=int(model.body_mocapid[_name2id(model, B, "prop:box")]),
        box_geom=_name2id(model, G, "prop:box"),
        occluder_mocap=int(model.body_mocapid[occ_body]) if occ_body >= 0 else -1,
        occluder_geom=mujoco.mj_name2id(model, G, "occluder"),
        lights=np.array([_name2id(model, mujoco.mjtObj.mjOBJ_LIGHT, n) for n in ("light:key", "light:fill")]),
        key_bodies=np.array([_name2id(model, B, n) for n in subject.key_bodies]),
        center=np.asarray(center, dtype=float).copy(),
        box_offset=np.zeros((2, 3)) if subject.box_offset is None else np.array(subject.box_offset, dtype=float),
        box_in_scene=subject.box_offset is not None,
        subject=subject.name,
    )


def hold_in_range(qpos: np.ndarray, qvel: np.ndarray, ids: SceneIds) -> None:
    """Keep the camera bot inside :data:`~looking.config.CAMBOT_RANGES`, in place: a joint
    past a bound is put back on it and stopped. Called after every hand control period (a
    joint overshoots by at most its top speed times ``hand_control_dt`` in between), instead
    of limit constraints that would couple the bot to the hand in the solver."""
    q = qpos[ids.cambot_qpos]
    # Almost always inside: a check on four floats (6 us here, against 10 for the arrays' clip;
    # ten calls per agent step, under 1 % of its physics).
    if all(lo <= x <= hi for (lo, hi), x in zip(CAMBOT_RANGES, q.tolist())):
        return
    held = np.clip(q, _RANGE_LO, _RANGE_HI)
    out = held != q
    qpos[ids.cambot_qpos[out]] = held[out]
    qvel[ids.cambot_dof[out]] = 0.0


_RANGE_LO = np.array([lo for lo, _ in CAMBOT_RANGES])
_RANGE_HI = np.array([hi for _, hi in CAMBOT_RANGES])


def set_box_size(model: mujoco.MjModel, geom: int, half_extents: np.ndarray) -> None:
    """Resize a box geom at run time, keeping collision bounds consistent."""
    model.geom_size[geom] = half_extents
    model.geom_rbound[geom] = float(np.linalg.norm(half_extents))
    model.geom_aabb[geom] = np.concatenate([np.zeros(3), half_extents])
