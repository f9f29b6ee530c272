"""A whole body: the humanoid that ``gymnasium`` ships (``envs/mujoco/assets/humanoid.xml``),
held at its torso, writhing under the Perlin driver.

What we fix, and why:

- **Held at the torso.** Its free root joint is removed, so the torso stays where the model
  stands it (1.4 m up) and the limbs writhe about it, as the hand writhes on its forearm. The
  feet just reach the floor.
- **Position servos instead of motors, and gravity compensated.** The model's 17 torque motors
  would pin each joint at a limit (a smooth random torque against a weak joint spring); a
  critically damped position servo per joint over the joint's range follows the driver's smooth
  targets, as the hand's actuators do. Gravity compensation lets the servos move the limbs
  anywhere in range instead of holding them up.
- **4 ms implicit integration** instead of RK4 at 3 ms: a whole number of steps per 20 ms
  control period, and a quarter of the cost.

Targets far apart on the body, at different scales: the right elbow, the left knee and the
right hip's flexion.
"""

from __future__ import annotations

import mujoco

from looking.env.subjects.base import (
    Subject,
    add_joint_sensors,
    hold_free_roots,
    joint_registry,
    package_dir,
    remove_lights,
    servo_positions,
)
from looking.errors import MissingInput

#: Servo stiffness per joint, N m/rad: the model's motor gear (its torque at control 1),
#: so the strong hips and knees stay strong and the arms light.
_KP = {
    "abdomen_y": 100.0,
    "abdomen_z": 100.0,
    "abdomen_x": 100.0,
    "right_hip_x": 100.0,
    "right_hip_z": 100.0,
    "right_hip_y": 300.0,
    "right_knee": 200.0,
    "left_hip_x": 100.0,
    "left_hip_z": 100.0,
    "left_hip_y": 300.0,
    "left_knee": 200.0,
    "right_shoulder1": 25.0,
    "right_shoulder2": 25.0,
    "right_elbow": 25.0,
    "left_shoulder1": 25.0,
    "left_shoulder2": 25.0,
    "left_elbow": 25.0,
}


def load_humanoid_spec() -> mujoco.MjSpec:
    """gymnasium's humanoid, held at the torso, servoed and gravity-compensated (see module)."""
    path = package_dir("gymnasium", "envs", "mujoco", "assets", "humanoid.xml")
    if not path.is_file():
        raise MissingInput(f"the humanoid model is missing from {path} (gymnasium's MuJoCo assets)")
    spec = mujoco.MjSpec.from_file(str(path))
    remove_lights(spec)
    hold_free_roots(spec)
    for camera in list(spec.cameras):
        spec.delete(camera)  # its tracking cameras follow a free body that no longer moves
    for body in spec.bodies:
        body.gravcomp = 1.0
    servo_positions(spec, _KP)
    # The hip-knee tendons only serve gymnasium's reward; without motors they are inert.
    spec.option.timestep = 0.004
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.solver = mujoco.mjtSolver.mjSOL_NEWTON
    spec.option.iterations = 50
    add_joint_sensors(spec)
    return spec


HUMANOID = Subject(
    name="humanoid",
    description="gymnasium's MuJoCo humanoid, held at the torso, 17 servoed joints",
    load=load_humanoid_spec,
    # The pelvis, not the chest: the bot's elevation stays at or above the centre's plane, and
    # from the pelvis's height a camera half a metre away still sees the knee below it.
    center_bodies=("pelvis",),
    key_bodies=("torso", "lwaist", "pelvis", "right_lower_arm", "left_lower_arm", "right_shin", "left_shin", "right_foot", "left_foot"),
    registry=joint_registry,
    aliases={
        "right_elbow": "joint:right_elbow",
        "left_knee": "joint:left_knee",
        "right_hip": "joint:right_hip_y",
        "right_shoulder": "joint:right_shoulder1",
        "abdomen": "joint:abdomen_y",
    },
    floor_geom="floor",
    collision_groups=(0,),
    visual_groups=(0,),
    box_offset=None,
    overview_offset=(2.2, 1.6, 0.6),
    targets=("right_elbow", "left_knee", "right_hip"),
)
