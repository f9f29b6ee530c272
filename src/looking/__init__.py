"""looking: a camera robot that learns where to look by self-prediction.

Implementation of "Learning to Look by Self-Prediction": a predictor network learns
the discounted future sums of a Shadow hand's sensors from pixels, and a D4PG camera
agent is rewarded with minus the predictor's error on a chosen target sensor.
"""

import os as _os

# Headless rendering through EGL unless the user chose a backend; this must happen
# before anything imports mujoco, which picks its GL backend at import time.
_os.environ.setdefault("MUJOCO_GL", "egl")
if _os.environ["MUJOCO_GL"] == "egl":
    _os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

__version__ = "0.1.0"

from looking.config import CameraConfig, EnvConfig  # noqa: E402
from looking.env.gym import make_env  # noqa: E402
from looking.env.vector import make_vec_env  # noqa: E402

__all__ = ["CameraConfig", "EnvConfig", "make_env", "make_vec_env", "__version__"]
