"""A parallel gripper on an arm: the Fetch robot that ``gymnasium-robotics`` ships
(``envs/assets/fetch/reach.xml``), its arm and gripper writhing under the Perlin driver.

What we fix, and why:

- **The gripper is the subject; the rest of the robot stands still.** The mobile base, the
  torso lift and the head have their joints removed (fixed where the model puts them), and the
  mocap weld that gymnasium-robotics steers the gripper with is removed with its mocap body,
  the table and the goal marker.
- **Position servos on the seven arm joints**, which the model leaves without actuators, and
  one servo on the right finger with the left finger tied to it (an equality), so the gripper
  opens and closes as one parallel jaw. The arm's bodies are gravity-compensated, as Fetch's own
  controller does.
- **The arm's joints are limited to a workspace about its home pose** (straight ahead): the
  shoulder, upper arm and elbow tremble within ±0.02 rad, the forearm roll and wrist flex move
  within ±0.35 rad, the wrist roll through a half turn (the jaw looks the same turned by half a
  turn, so a roll over a whole turn could be read from pixels only up to that half). The Perlin
  driver's targets spend much of an episode at the ends of their ranges, and with the arm freer
  (±0.15 to ±0.3 rad, until 2026-12-24) the gripper wandered a median 0.44 m from the point the
  camera circles; now about 0.1 m, as the hand's palm moves with its wrist.
"""

from __future__ import annotations

import math

import mujoco

from looking.env.subjects.base import Subject, add_joint_sensors, joint_registry, package_dir, remove_lights, servo_positions
from looking.errors import MissingInput

#: The arm's joints: workspace (rad) about the home pose, and servo stiffness (N m/rad).
ARM_JOINTS: dict[str, tuple[tuple[float, float], float]] = {
    "robot0:shoulder_pan_joint": ((-0.02, 0.02), 400.0),
    "robot0:shoulder_lift_joint": ((-0.02, 0.02), 400.0),
    "robot0:upperarm_roll_joint": ((-0.02, 0.02), 400.0),
    "robot0:elbow_flex_joint": ((-0.02, 0.02), 400.0),
    "robot0:forearm_roll_joint": ((-0.35, 0.35), 200.0),
    "robot0:wrist_flex_joint": ((-0.35, 0.35), 200.0),
    "robot0:wrist_roll_joint": ((-math.pi / 2, math.pi / 2), 200.0),
}
_FIXED_JOINTS = (
    "robot0:slide0",
    "robot0:slide1",
    "robot0:slide2",
    "robot0:torso_lift_joint",
    "robot0:head_pan_joint",
    "robot0:head_tilt_joint",
)


def load_fetch_spec() -> mujoco.MjSpec:
    """gymnasium-robotics' Fetch, the gripper servoed on a still robot (see module)."""
    path = package_dir("gymnasium_robotics", "envs", "assets", "fetch", "reach.xml")
    if not path.is_file():
        raise MissingInput(f"the Fetch model is missing from {path} (gymnasium-robotics' assets)")
    spec = mujoco.MjSpec.from_file(str(path))
    for eq in list(spec.equalities):
        spec.delete(eq)  # the mocap weld
    for body in ("robot0:mocap", "table0", "floor0"):
        spec.delete(spec.body(body))
    remove_lights(spec)
    for name in _FIXED_JOINTS:
        spec.delete(spec.joint(name))
    for body in spec.bodies:
        body.gravcomp = 1.0
    for name, (rng, _) in ARM_JOINTS.items():
        joint = spec.joint(name)
        joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        joint.range = list(rng)
    servo_positions(spec, {name: kp for name, (_, kp) in ARM_JOINTS.items()}, dampratio=0.0)  # the joints' own damping
    servo_positions(spec, {"robot0:r_gripper_finger_joint": 30000.0}, dampratio=0.0)
    spec.add_equality(
        type=mujoco.mjtEq.mjEQ_JOINT, objtype=mujoco.mjtObj.mjOBJ_JOINT, name1="robot0:l_gripper_finger_joint", name2="robot0:r_gripper_finger_joint"
    )
    add_joint_sensors(spec)
    return spec


FETCH_GRIPPER = Subject(
    name="fetch_gripper",
    description="gymnasium-robotics' Fetch: a parallel gripper on a 7-joint arm, the rest of the robot still; its arm servoed",
    load=load_fetch_spec,
    center_bodies=("robot0:gripper_link",),
    key_bodies=(
        "robot0:gripper_link",
        "robot0:r_gripper_finger_link",
        "robot0:l_gripper_finger_link",
        "robot0:wrist_roll_link",
        "robot0:wrist_flex_link",
    ),
    registry=lambda model, subject: joint_registry(model, subject, strip="robot0:"),
    aliases={"gripper_opening": "joint:r_gripper_finger_joint", "wrist_roll": "joint:wrist_roll_joint", "wrist_flex": "joint:wrist_flex_joint"},
    floor_geom="floor0",
    collision_groups=(0,),
    visual_groups=(0,),
    box_offset=None,
    overview_offset=(0.9, 0.7, 0.6),
    targets=("gripper_opening", "wrist_roll", "wrist_flex"),
)
