"""The MuJoCo scene, composed with MjSpec: hand, box prop, camera bot, lights, occluder.

The Shadow hand (20 actuators, tendon-coupled, 92 touch sensors) is loaded from the
installed ``gymnasium-robotics`` package, never copied into this repository. We load its
touch-sensor block-manipulation model, delete the block, the goal and the light, and
add our own pieces.

Camera bot kinematics (all joints velocity-servoed, see :func:`_add_cambot`)::

    base (at the hand centre) --azimuth: hinge about world z
      elevation: hinge lifting the arm from the horizontal plane, 0..pi over the top
        distance: slide along the arm, 0.2..2 m
          yaw: hinge about the camera's own vertical axis; the camera looks back
               along the arm at the hand when yaw = 0
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from looking.config import CAMBOT_RANGES, EnvConfig
from looking.env.camera import CameraGeometry
from looking.errors import MissingInput

#: Camera bot joint names, in action order.
CAMBOT_JOINTS: tuple[str, ...] = ("cambot:azimuth", "cambot:elevation", "cambot:distance", "cambot:yaw")
#: Geom group of the hand's low-polygon collision geoms (the model's ``DC_Hand`` class).
COLLISION_GROUP = 4
#: Geom group of the hand's visual meshes (the model's ``D_Vizual`` class).
VISUAL_GROUP = 1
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
#: Bodies whose positions stand for "the hand" when deciding whether it is in view.
HAND_KEY_BODIES: tuple[str, ...] = (
    "robot0:wrist",
    "robot0:palm",
    "robot0:ffdistal",
    "robot0:mfdistal",
    "robot0:rfdistal",
    "robot0:lfdistal",
    "robot0:thdistal",
)

_HAND_MODEL_FILE = "manipulate_block_touch_sensors.xml"


def hand_asset_dir() -> Path:
    """Directory of the Shadow hand MJCF files inside the installed gymnasium-robotics.

    Found without importing the package (its import prints warnings and pulls in all
    its environments).
    """
    spec = importlib.util.find_spec("gymnasium_robotics")
    if spec is None or not spec.submodule_search_locations:
        raise ModuleNotFoundError("gymnasium-robotics is not installed; it provides the Shadow hand model (pip install gymnasium-robotics)")
    path = Path(next(iter(spec.submodule_search_locations))) / "envs" / "assets" / "hand"
    if not (path / _HAND_MODEL_FILE).is_file():
        raise MissingInput(f"the Shadow hand model {_HAND_MODEL_FILE} is missing from {path}")
    return path


@dataclass(frozen=True)
class SceneIds:
    """Indices into the compiled model that the task needs every step."""

    cambot_qpos: np.ndarray
    """qpos addresses of the 4 camera bot joints, action order."""
    cambot_dof: np.ndarray
    """qvel addresses of the 4 camera bot joints."""
    cambot_actuators: np.ndarray
    """Actuator ids of the 4 camera bot velocity servos."""
    hand_actuators: np.ndarray
    """Actuator ids of the hand's 20 position actuators."""
    hand_qpos: np.ndarray
    """qpos addresses of the hand's hinge joints."""
    hand_joint_ranges: np.ndarray
    """(n, 2) ranges of those joints."""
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
    hand_key_bodies: np.ndarray
    """Body ids whose positions stand for the hand (see HAND_KEY_BODIES)."""
    hand_center: np.ndarray
    """(3,) world point the camera bot orbits: between palm and middle knuckle."""


def _name2id(model: mujoco.MjModel, obj: mujoco.mjtObj, name: str) -> int:
    i = mujoco.mj_name2id(model, obj, name)
    if i < 0:
        raise KeyError(f"{obj.name} {name!r} not found in the scene model")
    return i


def _load_hand_spec() -> mujoco.MjSpec:
    spec = mujoco.MjSpec.from_file(str(hand_asset_dir() / _HAND_MODEL_FILE))
    # The block and its goal belong to gymnasium-robotics' task, the light we replace.
    for body in ("object", "target"):
        spec.delete(spec.body(body))
    spec.delete(spec.light("light0"))
    return spec


def hand_model_timestep() -> float:
    """The physics step, in seconds, that the installed hand model ships with (the scene's
    unless ``EnvConfig.physics_timestep`` sets another)."""
    return float(_load_hand_spec().option.timestep)


def _hand_center(spec: mujoco.MjSpec) -> np.ndarray:
    """The hand's centre at its default pose: midway between palm and middle knuckle."""
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    palm = data.xpos[_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "robot0:palm")]
    knuckle = data.xpos[_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "robot0:mfknuckle")]
    return 0.5 * (palm + knuckle)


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
    spec = _load_hand_spec()
    center = _hand_center(spec)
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
    spec.geom("floor0").material = "floor:checker"
    spec.geom("floor0").group = FLOOR_GROUP
    for material in spec.materials:
        material.reflectance = 0.0
    spec.material("robot0:MatColl").specular = 0.3
    # The collision geoms are what the agent sees by default: make them opaque (the
    # model ships some at alpha 0.1, and transparent geoms cost a sorted second pass).
    for geom in spec.geoms:
        if geom.group == COLLISION_GROUP and geom.name.startswith("robot0:C_"):
            geom.rgba = [0.55, 0.6, 0.68, 1.0]

    if cfg.physics_timestep is not None:
        spec.option.timestep = cfg.physics_timestep
    _add_cambot(spec, cfg, center)

    for name, direction in (("light:key", (0.3, 0.3, -1.0)), ("light:fill", (-0.4, -0.2, -1.0))):
        light = wb.add_light(name=name, pos=[center[0], center[1], 3.0], dir=list(direction))
        light.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
        light.castshadow = not fast_rendering and name == "light:key"
        light.diffuse = [0.5, 0.5, 0.5]
        light.specular = [0.1, 0.1, 0.1]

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

    # Third-person view looking at the hand from the side and above.
    eye = center + np.array([0.75, 0.55, 0.55])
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
    ids = _collect_ids(model, cfg, center)
    return model, ids


def _collect_ids(model: mujoco.MjModel, cfg: EnvConfig, center: np.ndarray) -> SceneIds:
    J, A, B, G = mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_ACTUATOR, mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_GEOM
    cam_joints = [_name2id(model, J, n) for n in CAMBOT_JOINTS]
    hand_joints = [
        j for j in range(model.njnt) if model.joint(j).name.startswith("robot0:") and model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
    ]
    hand_acts = [a for a in range(model.nu) if model.actuator(a).name.startswith("robot0:")]
    if len(hand_acts) != 20:
        raise RuntimeError(f"expected the Shadow hand's 20 actuators, found {len(hand_acts)}")
    occ_body = mujoco.mj_name2id(model, B, "occluder")
    return SceneIds(
        cambot_qpos=np.array([model.jnt_qposadr[j] for j in cam_joints]),
        cambot_dof=np.array([model.jnt_dofadr[j] for j in cam_joints]),
        cambot_actuators=np.array([_name2id(model, A, n) for n in CAMBOT_JOINTS]),
        hand_actuators=np.array(hand_acts),
        hand_qpos=np.array([model.jnt_qposadr[j] for j in hand_joints]),
        hand_joint_ranges=model.jnt_range[hand_joints].copy(),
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
        hand_key_bodies=np.array([_name2id(model, B, n) for n in HAND_KEY_BODIES]),
        hand_center=np.asarray(center, dtype=float).copy(),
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
