"""The paper's subject: the Shadow hand of ``gymnasium-robotics`` (20 position actuators,
tendon-coupled fingers, 92 touch sensors), on its fixed forearm.

We load its touch-sensor block-manipulation model and delete the block, the goal and the light
(they belong to gymnasium-robotics' task). Its sensors are the paper's; see
:func:`hand_registry` for their names.
"""

from __future__ import annotations

from pathlib import Path

import mujoco

from looking.env.subjects.base import Subject, package_dir
from looking.errors import MissingInput

#: Geom group of the hand's low-polygon collision geoms (the model's ``DC_Hand`` class).
COLLISION_GROUP = 4
#: Geom group of the hand's visual meshes (the model's ``D_Vizual`` class).
VISUAL_GROUP = 1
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
#: Upper bound of a touch reading, newtons. Readings are clamped to it. Measured over
#: 20 Perlin-driven episodes (docs/environment.md): fingertip sums are non-zero in
#: 8-24% of steps, with median 5 N and 99% of non-zero values below 37 N.
TOUCH_MAX_N = 40.0
#: The paper's targets, registry alias -> registry name (see :func:`hand_registry`).
ALIASES: dict[str, str] = {
    "little_finger_touch": "tip_touch:lf",
    "forefinger_root": "joint:FFJ2",
    "thumb_root": "joint:THJ4",
    "wrist_flexion": "joint:WRJ0",
    "wrist_deviation": "joint:WRJ1",
}
_FINGERS = ("ff", "mf", "rf", "lf", "th")
_HAND_MODEL_FILE = "manipulate_block_touch_sensors.xml"


def hand_asset_dir() -> Path:
    """Directory of the Shadow hand MJCF files inside the installed gymnasium-robotics.

    Found without importing the package (its import prints warnings and pulls in all
    its environments).
    """
    path = package_dir("gymnasium_robotics", "envs", "assets", "hand")
    if not (path / _HAND_MODEL_FILE).is_file():
        raise MissingInput(f"the Shadow hand model {_HAND_MODEL_FILE} is missing from {path}")
    return path


def load_hand_spec() -> mujoco.MjSpec:
    """The hand alone: the block, its goal and the model's light deleted; the collision geoms
    (what the agent sees by default) opaque."""
    spec = mujoco.MjSpec.from_file(str(hand_asset_dir() / _HAND_MODEL_FILE))
    for body in ("object", "target"):
        spec.delete(spec.body(body))
    spec.delete(spec.light("light0"))
    spec.material("robot0:MatColl").specular = 0.3
    # The model ships some collision geoms at alpha 0.1, and transparent geoms cost a sorted
    # second pass.
    for geom in spec.geoms:
        if geom.group == COLLISION_GROUP and geom.name.startswith("robot0:C_"):
            geom.rgba = [0.55, 0.6, 0.68, 1.0]
    return spec


def hand_registry(model: mujoco.MjModel, subject: Subject) -> dict:
    """Every nameable sensor of the hand in ``model``, aliases included:

    - ``joint:<J>`` for every joint-angle sensor of the model (``robot0:Sjp_<J>``), in
      radians, bounded by the joint's range.
    - ``touch:<S>`` for every one of the 92 touch sensors (``robot0:TS_<S>``), in newtons,
      bounded by [0, TOUCH_MAX_N].
    - ``tip_touch:<finger>`` for ``ff mf rf lf th``: the sum of that finger's distal
      segment touch sensors (``<finger>tip_*``, five pads each), bounded by [0, TOUCH_MAX_N].

    The paper's five targets are aliases (the OpenAI model numbers Shadow's joints from
    the tip, J0 distal, so Shadow's J4..J1 are this model's J3..J0 for the fingers):

    - ``little_finger_touch`` = ``tip_touch:lf``: the little fingertip is what touches the
      box prop (paper 4.6), so we sum its five distal pads.
    - ``forefinger_root`` = ``joint:FFJ2``: flexion of the forefinger's root (MCP) joint,
      the biggest visible motion of that finger (FFJ3 is its small sideways abduction).
    - ``thumb_root`` = ``joint:THJ4``: rotation of the thumb's base, the root of its chain.
    - ``wrist_flexion`` = ``joint:WRJ0``: range -40..28 degrees about the palm's x axis,
      Shadow's flexion/extension (WRJ1 in Shadow's numbering).
    - ``wrist_deviation`` = ``joint:WRJ1``: range -28..8 degrees about the y axis,
      Shadow's radial/ulnar deviation (WRJ2 in Shadow's numbering).
    """
    from looking.env.sensors import SensorSpec, add_aliases

    reg: dict[str, SensorSpec] = {}
    for i in range(model.nsensor):
        full = model.sensor(i).name
        if model.sensor_type[i] == mujoco.mjtSensor.mjSENS_JOINTPOS and full.startswith("robot0:Sjp_"):
            joint = int(model.sensor_objid[i])
            short = full.removeprefix("robot0:Sjp_")
            lo, hi = (float(x) for x in model.jnt_range[joint])
            reg[f"joint:{short}"] = SensorSpec(
                f"joint:{short}", "joint", (i,), (lo, hi), "rad", joint, (), f"angle of joint {model.joint(joint).name}"
            )
        elif model.sensor_type[i] == mujoco.mjtSensor.mjSENS_TOUCH and full.startswith("robot0:TS_"):
            short = full.removeprefix("robot0:TS_")
            site = int(model.sensor_objid[i])
            reg[f"touch:{short}"] = SensorSpec(f"touch:{short}", "touch", (i,), (0.0, TOUCH_MAX_N), "N", -1, (site,), f"touch sensor {full}")
    for finger in _FINGERS:
        pads = [s for s in reg.values() if s.kind == "touch" and s.name.startswith(f"touch:{finger}tip_")]
        if pads:
            name = f"tip_touch:{finger}"
            reg[name] = SensorSpec(
                name,
                "touch",
                tuple(i for p in pads for i in p.sensor_ids),
                (0.0, TOUCH_MAX_N),
                "N",
                -1,
                tuple(s for p in pads for s in p.site_ids),
                f"sum of the {len(pads)} touch pads of the {finger} fingertip",
            )
    return add_aliases(reg, subject.aliases)


SHADOW_HAND = Subject(
    name="shadow_hand",
    description="the paper's Shadow hand (gymnasium-robotics), 20 position actuators, 92 touch sensors; the box prop above its palm",
    load=load_hand_spec,
    center_bodies=("robot0:palm", "robot0:mfknuckle"),
    key_bodies=HAND_KEY_BODIES,
    registry=hand_registry,
    aliases=ALIASES,
    floor_geom="floor0",
    collision_groups=(COLLISION_GROUP,),
    visual_groups=(VISUAL_GROUP,),
    # Above the palm and fingers, where curling fingers reach it.
    box_offset=((-0.04, -0.07, 0.05), (0.04, 0.02, 0.09)),
    targets=tuple(ALIASES),
)
